"""Tire-road contact (Ch.4): normal pressure, beam-spring stick-slip as a QP/LCP, PSECR sensor model."""
