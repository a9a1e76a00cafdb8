"""Metrics on synthetic run folders written with the real log writer, so every answer is known."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from world.analysis.metrics import arrival_time, compute_metrics, formation_errors
from comms.runlog import LogParams, LogWriter, vehicle_log_path, world_log_path

F = 30.0
WP = (500.0, 0.0)
T = 0.2
# a square cell of side f, axis-aligned: every vehicle sits on a vertex of its nearest peer's cell
OFFSETS = {0: (-15.0, -15.0), 1: (15.0, -15.0), 2: (-15.0, 15.0), 3: (15.0, 15.0)}
EST_OFFSET = (3.0, 4.0)        # estimate - truth, m  -> position RMSE 5
PSI_OFFSET_DEG = 2.0
U_OFFSET = 0.1
PEER_ERR = (0.0, 2.0)          # believed - true peer position -> belief error 2 m
PEER_AGE = 1.5


def _scenario_toml(name: str, obstacles: list[dict], criteria: str = "") -> str:
    lines = [f'[run]\nname = "{name}"\nseed = 3\n', f"[mission]\nwaypoint = [{WP[0]}, {WP[1]}]\n",
             f"[guidance]\nf = {F}\n", "[world]\nt_max_s = 1500.0\n", criteria]
    for vid, (dx, dy) in OFFSETS.items():
        lines.append(f"[[vehicles]]\nid = {vid}\nposition = [{dx}, {dy}]\n")
    for ob in obstacles:
        lines.append("[[obstacles]]\n" + "".join(
            f"{k} = {json.dumps(v) if not isinstance(v, str) else chr(34) + v + chr(34)}\n"
            for k, v in ob.items()))
    return "\n".join(lines)


def center(t):
    return np.array([min(1.5 * t, WP[0]), 0.0])


def true_state(vid, t, path_shift=None):
    x = np.zeros(12)
    c = center(t)
    dx, dy = OFFSETS[vid]
    x[6], x[7] = c[0] + dx, c[1] + dy
    if path_shift is not None:
        x[6:8] += path_shift(vid, t)
    x[0] = 1.5 if 1.5 * t < WP[0] else 0.0
    x[11] = math.radians(10.0)
    return x


def make_run(run_dir, *, t_end=400.0, name="sim1-synthetic", dead=None, obstacles=None,
             path_shift=None, status="completed", truncate=False, late_death=None, criteria=""):
    """Write a run folder: 4 vehicles on an exact square lattice cruising to the way-point.

    ``dead = (vid, t)`` kills one vehicle; ``path_shift(vid, t) -> (2,)`` bends true paths."""
    obstacles = [{"kind": "circle", "center": [250.0, 200.0], "radius": 20.0}] if obstacles is None \
        else obstacles
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "scenario.toml").write_text(_scenario_toml(name, obstacles, criteria))
    lp = LogParams(flush_every=10_000, flush_s=1000.0)
    ids = sorted(OFFSETS)
    n_steps = int(round(t_end / T))
    for vid in ids:
        t_death = dead[1] if dead and dead[0] == vid else math.inf
        with LogWriter(vehicle_log_path(run_dir, vid), lp) as w:
            w.write("start", vehicle=vid, x=true_state(vid, 0.0, path_shift), t=0.0, samples_per_tick=5)
            for k in range(n_steps):
                t = k * T
                if t >= t_death:
                    break
                x = true_state(vid, t, path_shift)
                xh = x.copy()
                xh[6] += EST_OFFSET[0]
                xh[7] += EST_OFFSET[1]
                xh[11] += math.radians(PSI_OFFSET_DEG)
                xh[0] += U_OFFSET
                P = np.full(12, 0.01)
                P[6] = P[7] = 9.0 if vid != 1 else 1.0     # vehicle 1: 2 sigma = 2 m < |3| and |4|
                peers = [j for j in ids if j != vid and not (dead and dead[0] == j and t >= dead[1])]
                ppos = [true_state(j, t, path_shift)[6:8] + PEER_ERR for j in peers]
                w.write("step", t=t, x=x, xhat=xh, Pdiag=P, y=x, u=[0.0, 0.0, 100.0],
                        cmd=(0.0, 1.5, 0.0, 0.0), force=[1.0, 0.0], peers=peers, peer_pos=ppos,
                        peer_var=[1.0] * len(peers), peer_age=[PEER_AGE] * len(peers),
                        used=12, gated=0, nobs=0)
            # comms: link 1->0 delivers 3 of 4 (latencies 0.5, 0.7, 0.9); every other link 2 of 2
            for snd in ids:
                if snd == vid:
                    continue
                if (snd, vid) == (1, 0):
                    for seq, (ok, lat, why) in enumerate([(True, 0.5, "ok"), (True, 0.7, "ok"),
                                                          (False, None, "loss"), (True, 0.9, "ok")]):
                        w.write("rx", t=4.0 * seq, sender=snd, seq=seq + 1, t_send=4.0 * seq,
                                delivered=ok, t_arrive=4.0 * seq + lat if ok else math.inf, reason=why)
                else:
                    for seq in range(2):
                        w.write("rx", t=4.0 * seq, sender=snd, seq=seq + 1, t_send=4.0 * seq,
                                delivered=True, t_arrive=4.0 * seq + 0.5, reason="ok")
            w.write("end", t=t_end, x=true_state(vid, t_end, path_shift), counts={}, ukf_counts={},
                    peers_dropped=[])
    with LogWriter(world_log_path(run_dir), lp) as w:
        w.write("world_start", ids=ids, obstacles=obstacles, waypoint=list(WP), arrival_radius=3 * F)
        for k in range(int(t_end)):
            t = k + 1.0
            alive = [v for v in ids if not (dead and dead[0] == v and t > dead[1])]
            if dead and k == int(dead[1]):
                w.write("death", vehicle=dead[0], t=float(k), k=k, reason="silent")
            w.write("truth", k=k, t=t, ids=alive, x=[true_state(v, t, path_shift) for v in alive])
        if late_death is not None:     # a vehicle leaving at the stop, reported after the last tick
            w.write("death", vehicle=late_death, t=t_end, k=int(t_end), reason="liveliness lost")
        summary = {"stop_reason": "time limit", "t_end": t_end, "collisions": [],
                   "min_clearance": 1.0, "min_separation": F, "arrived_since": {}}
        w.write("world_end", **summary)
    if truncate:
        p = world_log_path(run_dir)
        data = p.read_bytes()
        p.write_bytes(data[:-7])
    (run_dir / "summary.json").write_text(json.dumps(summary))
    (run_dir / "run.json").write_text(json.dumps({"status": status, "wall_s": 12.5, "mode": "processes"}))
    return run_dir


def _strict_json(path):
    def bad(c):
        raise AssertionError(f"non-JSON constant {c} in {path}")
    return json.loads(path.read_text(), parse_constant=bad)


def expected_arrival(vid):
    dx, dy = OFFSETS[vid]
    x_needed = WP[0] - math.sqrt((3 * F) ** 2 - dy ** 2)   # centre x + dx must reach this
    return math.ceil((x_needed - dx) / 1.5)                # first whole tick (truth every 1 s)


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    d = make_run(tmp_path_factory.mktemp("runs") / "good")
    return d, compute_metrics(d)


def test_written_json_is_strict_and_complete(good_run):
    d, m = good_run
    on_disk = _strict_json(d / "metrics.json")
    assert on_disk == m
    assert m["status"] == "completed"
    assert m["warnings"] == [] or all("plain TOML" in w for w in m["warnings"])


def test_formation_error_zero_on_exact_lattice(good_run):
    _, m = good_run
    assert m["scalars"]["formation_error_final"] == pytest.approx(0.0, abs=1e-12)
    series = m["formation"]["series"]
    assert len(series["t"]) == 401 and max(series["mean"]) == pytest.approx(0.0, abs=1e-12)


def test_arrival_times_and_success(good_run):
    _, m = good_run
    for vid in OFFSETS:
        assert m["vehicles"][str(vid)]["arrival_time_s"] == expected_arrival(vid)
    assert m["scalars"]["arrival_time_max_s"] == max(expected_arrival(v) for v in OFFSETS)
    assert m["scalars"]["all_arrived"] is True
    assert m["success"]["criteria"] == "scenario"
    assert sorted(m["success"]["scenario"]) == sorted(m["success"]["sim1"])   # defaults = sim1's
    assert m["scalars"]["success"] is True and m["scalars"]["success_sim2"] is True
    assert m["scalars"]["collisions"] == 0


def test_clearance_and_separation(good_run):
    _, m = good_run
    # circle at (250, 200) r 20; the closest vehicle runs along y = 15: clearance 200 - 15 - 20
    assert m["scalars"]["min_clearance_m"] == pytest.approx(165.0, abs=1e-3)
    assert m["scalars"]["min_separation_m"] == pytest.approx(F)


def test_estimation_rmse(good_run):
    _, m = good_run
    s = m["scalars"]
    assert s["pos_rmse_m"] == pytest.approx(5.0)
    assert s["heading_rmse_deg"] == pytest.approx(PSI_OFFSET_DEG)
    assert s["speed_rmse_mps"] == pytest.approx(U_OFFSET)
    assert m["vehicles"]["0"]["pos_in_2sigma_frac"] == 1.0      # 2 sigma = 6 m > 3, 4
    assert m["vehicles"]["1"]["pos_in_2sigma_frac"] == 0.0      # 2 sigma = 2 m
    assert s["pos_in_2sigma_frac"] == pytest.approx(0.75)


def test_peer_belief_error_and_age(good_run):
    _, m = good_run
    s = m["scalars"]
    assert s["peer_error_mean_m"] == pytest.approx(2.0)
    assert s["peer_error_max_m"] == pytest.approx(2.0)
    assert s["aoi_mean_s"] == pytest.approx(PEER_AGE) and s["aoi_max_s"] == pytest.approx(PEER_AGE)
    assert set(m["peers"]["links"]) == {f"{j}->{i}" for i in OFFSETS for j in OFFSETS if i != j}
    assert s["peer_in_2sigma_frac"] == 1.0                       # 2 m <= 2 sqrt(1)


def test_link_delivery_and_latency(good_run):
    _, m = good_run
    link = m["comms"]["links"]["1->0"]
    assert link["sent"] == 4 and link["delivered"] == 3
    assert link["delivered_ratio"] == pytest.approx(0.75)
    assert link["latency_mean_s"] == pytest.approx(0.7)
    assert link["reasons"] == {"loss": 1, "ok": 3}
    assert m["comms"]["links"]["2->0"]["delivered_ratio"] == 1.0
    # 11 links x 2 + 4 on 1->0: 25 of 26 delivered
    assert m["scalars"]["delivered_ratio"] == pytest.approx(25 / 26)
    assert m["scalars"]["latency_mean_s"] == pytest.approx((0.5 * 22 + 0.5 + 0.7 + 0.9) / 25)


def test_dead_vehicle_and_truncated_log(tmp_path):
    d = make_run(tmp_path / "dead", t_end=200.0, dead=(3, 100.0), truncate=True)
    m = compute_metrics(d)
    assert m["vehicles"]["3"]["alive_at_end"] is False
    assert m["vehicles"]["3"]["death"]["reason"] == "silent"
    assert m["scalars"]["n_alive_end"] == 3
    assert m["scalars"]["success_sim1"] is False
    # three vehicles left on the lattice: still zero formation error
    assert m["scalars"]["formation_error_final"] == pytest.approx(0.0, abs=1e-12)
    assert any("truncated" in w for w in m["warnings"])
    _strict_json(d / "metrics.json")


def test_collision_and_formation_break_detected(tmp_path):
    # vehicle 2 drifts 10 m north-east per 100 s away from its vertex after t = 200 s; an obstacle
    # sits on the path of vehicles 0 and 1
    def shift(vid, t):
        return np.array([0.1, 0.1]) * max(t - 200.0, 0.0) if vid == 2 else np.zeros(2)
    obstacles = [{"kind": "rectangle", "center": [100.0, -15.0], "half_length": 2.0,
                  "half_breadth": 2.0, "heading": 0.3}]
    d = make_run(tmp_path / "coll", t_end=300.0, obstacles=obstacles, path_shift=shift)
    m = compute_metrics(d)
    assert m["scalars"]["min_clearance_m"] < 0
    # vehicles 0 and 1 both run along y = -15 through the box: one event each, counted once
    assert [c["kind"] for c in m["collisions"]["recomputed"]] == ["obstacle", "obstacle"]
    assert {c["vehicle"] for c in m["collisions"]["recomputed"]} == {0, 1}
    assert m["scalars"]["success_sim1"] is False and m["scalars"]["success_sim2"] is False
    assert m["scalars"]["formation_error_final"] > 0.05


SIM2_CRITERIA = ("[criteria]\nall_end_in_region = false\nall_reach_region = true\n"
                 "final_formation_max_f = 0.0\nclearance_positive = false\n")


def test_criteria_come_from_the_scenario_not_its_name(tmp_path):
    d = make_run(tmp_path / "s2", t_end=150.0, name="sim1-but-sim2-criteria", criteria=SIM2_CRITERIA)
    m = compute_metrics(d)
    assert sorted(m["success"]["scenario"]) == ["all_reached_within_3f", "no_collision"]
    assert m["success"]["table"]["all_reach_region"] is True
    # nobody got within 3 f in 150 s (centre at x = 225)
    assert m["scalars"]["success"] is False and m["scalars"]["all_arrived"] is False
    assert m["scalars"]["arrival_time_max_s"] is None


def test_arrival_time_requires_staying():
    t = np.arange(10.0)
    d = np.array([9, 5, 1, 1, 5, 1, 1, 1, 1, 1], float)
    assert arrival_time(t, d, 2.0) == 5.0
    assert arrival_time(t, np.append(d[:-1], 3.0), 2.0) is None
    assert arrival_time(t, np.where(t > 7, np.nan, d), 2.0) == 5.0   # dead after t = 7


def test_formation_error_of_displaced_vehicle():
    xy = np.array([[[0.0, 0.0], [F, 0.0], [0.0, F], [F + 6.0, F + 9.0]]])
    e = formation_errors(xy, F)
    # vehicle 3's nearest peer: 1 (dist sqrt(36+1521)) vs 2 (sqrt(1296+81)): 2 -> vertex (F, F)
    assert e[0, 3] == pytest.approx(math.hypot(6.0, 9.0) / F)
    assert e[0, :3] == pytest.approx([0.0, 0.0, 0.0])


def test_death_reported_after_the_last_tick_is_not_a_loss(tmp_path):
    d = make_run(tmp_path / "late", t_end=400.0, late_death=1)
    m = compute_metrics(d)
    assert m["vehicles"]["1"]["alive_at_end"] is True and m["vehicles"]["1"]["death"] is None
    assert m["scalars"]["n_alive_end"] == 4 and m["scalars"]["success"] is True
    assert any("after the last tick" in w for w in m["warnings"])
