"""State estimation: the scaled unscented sigma-point Kalman filter (sec. 5.2, Table 2)."""
from vehicle.estimation.ukf import SPUKF, UKFParams, UpdateReport

__all__ = ["SPUKF", "UKFParams", "UpdateReport"]
