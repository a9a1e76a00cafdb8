"""Measurement noise (Gauss-Markov bank, eqs. 63-75) and process noise (eqs. 79-80)."""
from vehicle.noise.measurement import (FAULT, MODE_NAMES, NOMINAL, GaussMarkovBank, MeasurementNoiseParams,
                                       mix, rate_limit, simulate_noise, stationary_noise_stats)
from vehicle.noise.process import ProcessNoise, ProcessNoiseParams, inject

__all__ = ["FAULT", "MODE_NAMES", "NOMINAL", "GaussMarkovBank", "MeasurementNoiseParams", "mix", "rate_limit",
           "simulate_noise", "stationary_noise_stats", "ProcessNoise", "ProcessNoiseParams", "inject"]
