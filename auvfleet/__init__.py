"""auvfleet's Python API: scenarios in, runs out, as numpy arrays and data frames.

    import auvfleet
    sc = auvfleet.load_scenario("sim1", overrides={"world": {"t_max_s": 60.0}})
    run = auvfleet.run(sc, seed=1)                 # in-process by default; inprocess=False: real processes
    run.metrics["status"], run.vehicles[0].x[-1]   # the report's metrics; vehicle 0's last true state
    run.to_pandas("step")                          # one table per log kind (the interop extra)
    run.view()                                     # the HTML replay, RUN_DIR/view.html
    auvfleet.sweep("config/experiments/smoke.toml", runner="inprocess", jobs=1)

The rightmost layer: it only composes ``config``, ``world`` and the run folder; the command line
(``auvfleet`` = ``world.runtime.cli:main``) is unchanged.
"""
from auvfleet.api import Run, SweepResult, VehicleData, load, load_scenario, run, sweep

__all__ = ["Run", "SweepResult", "VehicleData", "load", "load_scenario", "run", "sweep"]
