from dataclasses import replace
from singletrack.analysis import scenarios as sc
from singletrack.mpc.eic import EICGains
orig = sc.EICTracking
import sys
for noise in (False, True):
  for sb in (0.02, 0.1, 0.3, 1.0, 10.0):
    spec = sc.SCENARIOS["eight-tracking"]
    sc.SCENARIOS["eight-tracking"] = replace(spec, noise=noise)
    sc.EICTracking = lambda plant, ref, sb=sb: orig(plant, ref, gains=EICGains(sigma_blend=sb))
    r = sc.run_scenario("eight-tracking", t_final=60.0)
    sc.SCENARIOS["eight-tracking"] = spec
    m = r.metrics; print(noise, sb, m["termination"], m["t_end_s"], "rms %.2f max %.2f roll %.1f lfs %.3f" % (m["rms_position_error_m"], m["max_position_error_m"], m["max_roll_deg"], m["max_slip_ratio_front"]))
