"""The DP system as a trainee drives it: full joystick, spins, Auto position at speed, faults,
absurd commands (docs/decisions.md, "Observer at high rate of turn", "Innovation supervisor")."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim.config import load_vessel
from sim.dp.modes import DPSystem
from sim.dp.observer import ObserverGains, build_observer, frozen_rate_matrix, position_only_gains, vessel_matrices
from sim.experiments.operator_stress import Scale, make_script, run_script, script_rng
from sim.plant.vessel import VesselModel
from sim.simulation import Simulation

RATES = np.radians([0, 20, 40, 60, 90, 120, 180])
SHORT_RUN = [(scn, 1, i) for scn in ("calm", "current", "training") for i in range(6)]
NAMED = [("training", 1, 60), ("current", 1, 192), ("training", 1, 162), ("training", 1, 140), ("current", 1, 59)]
SUPPLY = ("supply-training", 1, 37, False, 300.0)   # Froude-scaled, the final hold cut to 300 s of its 975 s


def _run(job):
    return run_script(*job)


@pytest.fixture(scope="module")
def scripts():
    """Every operator-stress script this file judges, run once on both cores (each is deterministic and
    independent of the others; results keyed by (scenario, seed, index))."""
    from concurrent.futures import ProcessPoolExecutor
    jobs = [SUPPLY] + SHORT_RUN + NAMED     # the longest first: the two workers end together
    with ProcessPoolExecutor(2) as ex:
        return dict(zip(jobs, ex.map(_run, jobs)))


def worst_frozen(g: ObserverGains) -> float:
    v = load_vessel("cybership2")
    M, D = vessel_matrices(v)
    A, Bu, *_ = build_observer(M, D, g)
    plant = VesselModel(v)
    return max(np.linalg.eigvals(frozen_rate_matrix(A, Bu, s * r, g, plant, u=u)).real.max()
               for s in (-1, 1) for r in RATES for u in (0.0, 1.0, 2.5))


def test_error_dynamics_hurwitz_at_every_rate_and_speed():
    assert worst_frozen(ObserverGains()) < -0.02
    assert worst_frozen(position_only_gains()) < -0.02


def test_body_fixed_accelerometer_states_are_unstable_when_turning():
    # the defect this design removes: a_f and a_w held in body axes
    assert worst_frozen(ObserverGains(accel_filter_earth=False)) > 0.05


def _dp(scenario="calm", seed=1):
    sim = Simulation.from_scenario(scenario, seed=seed)
    dp = DPSystem(sim.vessel, sim.scenario)
    sim.gnc = dp
    sim.run(2.0)
    return sim, dp


def _est_err(sim, dp):
    return math.hypot(dp.estimate.eta[0] - sim.x[0], dp.estimate.eta[1] - sim.x[1])


@pytest.mark.parametrize("scenario,joy,secs", [("calm", (0, 0, 1.0), 20), ("calm", (0.6, 0, 0.6), 10),
                                               ("training", (1.0, 0, 0), 15)])
def test_full_joystick_then_auto_position_recovers(scenario, joy, secs):
    """The raw-moment joystick (full yaw spins the vessel to ~120°/s), then Auto position at speed."""
    sim, dp = _dp(scenario)
    dp.set_gains("joystick", {"yaw_mode": "moment"})
    dp.request_mode("joystick")
    dp.set_joystick(*joy)
    worst = 0.0
    for _ in range(int(secs / sim.dt)):
        sim.step()
        worst = max(worst, _est_err(sim, dp))
    spin = abs(sim.x[5])
    dp.set_joystick(0, 0, 0)
    assert dp.request_mode("auto_position") == (True, "")
    for _ in range(int(90 / sim.dt)):
        sim.step()
        worst = max(worst, _est_err(sim, dp))
    sp = dp.reference.setpoint
    assert joy[2] < 1.0 or spin > math.radians(90)
    assert worst < 0.2
    assert math.hypot(sim.x[0] - sp[0], sim.x[1] - sp[1]) < 0.3
    assert abs(math.degrees(math.remainder(sim.x[2] - sp[2], 2 * math.pi))) < 5.0
    assert abs(math.degrees(sim.x[5])) < 1.0


def test_position_jump_is_rejected_then_followed_then_reset():
    """One reference that jumps 2 m: the jump sample is rejected, the reference moves as the vessel
    does afterwards so it is followed, and 2 s beyond the gate the estimate resets onto it."""
    sim, dp = _dp()
    dp.request_mode("auto_position")
    sim.run(5.0)
    sim.set_fault("position", "jump", 2.0)           # the reference now reads 2 m North
    kinds = {"position reference rejected": "rejected", "following the reference": "following",
             "position estimate reset": "reset"}
    seen = []
    for _ in range(int(4.0 / sim.dt)):
        sim.step()
        for a in dp.alarms:
            for text, kind in kinds.items():
                if text in a and kind not in seen:
                    seen.append(kind)
    assert seen == ["rejected", "following", "reset"]
    sim.run(10.0)      # the DP has moved her back the 2 m by then (0.11 m/s at 6 s, the estimate 0.11 m behind)
    assert dp.observer.resets["position"] == 1
    assert abs(dp.estimate.eta[0] - (sim.x[0] + 2.0)) < 0.1    # it follows the (only) reference


def test_scattered_heading_is_never_followed():
    sim, dp = _dp()
    dp.request_mode("auto_position")
    sim.run(5.0)
    sim.set_fault("heading", "noisy", 768)           # heading noise std 768 × 0.2°: anywhere on the circle
    worst = 0.0
    for _ in range(int(30 / sim.dt)):
        sim.step()
        worst = max(worst, abs(math.remainder(dp.estimate.eta[2] - sim.x[2], 2 * math.pi)))
    assert dp.observer.resets["heading"] == 0
    assert math.degrees(worst) < 5.0
    assert dp.mode == "auto_position"


def test_three_command_case_stays_alive_bounded_and_recovers():
    """allocation qp + heading noisy 768 + Auto position once sent τ to 3.6e27 and killed the QP."""
    server = pytest.importorskip("server.session")
    from server.commands import parse_command
    sim, dp = _dp("training")
    for kind, body in (("allocation", {"method": "qp"}),
                       ("fault", {"target": "heading", "mode": "noisy", "magnitude": 768}),
                       ("mode", {"mode": "auto_position"})):
        server.apply_command(sim, dp, parse_command(kind, body))
    peak = 0.0
    for _ in range(int(40 / sim.dt)):
        sim.step()
        peak = max(peak, float(np.max(np.abs(dp.tau_cmd) / dp.capacity)))
    assert peak <= 2.0 + 1e-9
    assert np.all(np.isfinite(sim.x))
    server.apply_command(sim, dp, parse_command("fault", {"target": "heading", "mode": "none", "magnitude": 0}))
    sim.run(60.0)
    sp = dp.reference.setpoint
    assert dp.mode == "auto_position"
    assert math.hypot(sim.x[0] - sp[0], sim.x[1] - sp[1]) < 0.3


COMMANDS = st.one_of(
    st.tuples(st.just("mode"), st.fixed_dictionaries({"mode": st.sampled_from(
        ["standby", "joystick", "joystick_heading", "auto_heading", "auto_position"])})),
    st.tuples(st.just("joystick"), st.fixed_dictionaries({a: st.floats(-1, 1) for a in ("surge", "sway", "yaw")})),
    st.tuples(st.just("setpoint"), st.fixed_dictionaries({"north": st.floats(-30, 30), "east": st.floats(-30, 30),
                                                          "heading_deg": st.floats(-180, 180)})),
    st.tuples(st.just("allocation"), st.fixed_dictionaries({"method": st.sampled_from(["pinv", "qp", "rudder"])})),
    st.tuples(st.just("fault"), st.fixed_dictionaries({
        "target": st.sampled_from(["position", "heading", "imu"]),
        "mode": st.sampled_from(["none", "dropout", "freeze", "jump", "drift", "noisy"]),
        "magnitude": st.floats(-1000, 1000)})),
    st.tuples(st.just("fault"), st.fixed_dictionaries({
        "target": st.sampled_from(["port", "starboard", "bow"]), "mode": st.sampled_from(["none", "trip"]),
        "magnitude": st.just(0.0)})),
    st.tuples(st.just("fault"), st.fixed_dictionaries({
        "target": st.sampled_from(["port", "starboard", "bow"]), "mode": st.sampled_from(["loss", "runaway"]),
        "magnitude": st.floats(0.05, 1.0)})),
    st.tuples(st.just("thruster"), st.fixed_dictionaries({
        "name": st.sampled_from(["port", "starboard", "bow"]), "enabled": st.booleans()})),
    st.tuples(st.just("sensor"), st.fixed_dictionaries({
        "name": st.sampled_from(["position", "heading", "wind"]), "selected": st.booleans()})),
    st.tuples(st.just("preset"),
              st.fixed_dictionaries({"name": st.sampled_from(["pid", "low", "high", "ch7", "default"])})),
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(COMMANDS, st.floats(0.1, 8.0)), min_size=1, max_size=8))
def test_random_valid_commands_keep_everything_finite_and_bounded(script):
    from server.commands import CommandError, parse_command
    from server.session import apply_command
    sim, dp = _dp("training")
    for (kind, body), hold in script:
        try:
            apply_command(sim, dp, parse_command(kind, body))
        except CommandError:
            pass                                      # a refusal is an answer, not a crash
        for _ in range(int(hold / sim.dt)):
            sim.step()
            if sim.step_count % sim.control_every == 1 and dp.mode != "standby":   # just after an update
                assert np.all(np.abs(dp.tau_cmd) <= 2.0 * dp.capacity + 1e-9)
        assert np.all(np.isfinite(sim.x)) and np.all(np.isfinite(dp.tau_cmd))
        if dp.estimate is not None:
            assert np.all(np.isfinite(dp.estimate.eta))


def test_operator_stress_short_run(scripts):
    """Six seeded scripts per scenario in fast time (the full run: docs/experiments.md)."""
    results = [scripts[j] for j in SHORT_RUN]
    judged = [r for r in results if not r["exceeds"]]
    assert len(judged) >= 12
    for r in results:
        assert math.isfinite(r["worst_estimate_m"])
    assert all(r["pass"] for r in judged), [r["replay"] for r in judged if not r["pass"]]


def test_scripts_scale_by_froude_to_a_larger_vessel():
    """The same draws make the same trainee on every vessel: times ×√k, setpoint jumps ×k, stick unchanged."""
    k = 64.0
    small, big = (make_script(script_rng(1, "training", 7), Scale(s)) for s in (1.0, k))
    assert [a.kind for a in small] == [a.kind for a in big]
    for a, b in zip(small, big):
        assert b.t == pytest.approx(8.0 * a.t, rel=1e-12)
        if a.kind == "setpoint":
            assert (b.args["dn"], b.args["de"]) == pytest.approx((k * a.args["dn"], k * a.args["de"]))
            assert b.args["heading_deg"] == a.args["heading_deg"]
        elif a.kind == "joystick":
            assert b.args == a.args
    assert Scale(k).hold["rate_deg_s"] == pytest.approx(1.0 / 8.0) and Scale(k).est_limit_m == 32.0


def test_operator_stress_passes_on_the_supply_vessel(scripts):
    """An 82.8 m vessel (k = 66) in Hs 1.5 m through a Froude-scaled script: estimate within 0.5 k m, then held
    within 0.3 k m and 5° with the 42 s mean rate under 1°/√k per s (docs/experiments.md)."""
    r = scripts[SUPPLY]
    assert r["k"] == pytest.approx(82.8 / 1.255) and not r["exceeds"]
    assert r["pass"] and r["resets"] == 0, r
    assert r["final_position_m"] < 3.0 and r["final_heading_deg"] < 2.0, r     # a DP operator's own bar


@pytest.mark.parametrize("scenario,index", [("training", 60), ("current", 192)])
def test_long_joystick_run_at_speed_in_a_current_needs_no_heading_reset(scripts, scenario, index):
    """The two scripts of the full run that reset the heading twice (r̂ 15°/s off the gyro at speed in a
    current) pass with the gyro assist, without a reset (docs/decisions.md, "Gyro assist")."""
    r = scripts[(scenario, 1, index)]
    assert r["resets"] == 0 and r["worst_estimate_m"] < 0.5 and r["pass"], r


def test_a_current_whose_munk_moment_outweighs_the_yaw_capacity_is_counted_apart(scripts):
    """training #162: 2.7 m/s of current for 7 s; its drag is within the sway capacity, its Munk moment
    is seven times the yaw capacity, so the script is not judged."""
    r = scripts[("training", 1, 162)]
    assert r["exceeds"] and "yaw capacity" in r["exceeds"], r


def test_rate_joystick_holds_the_commanded_rate_of_turn():
    sim, dp = _dp()
    dp.request_mode("joystick")
    dp.set_joystick(0, 0, 0.5)
    sim.run(20.0)
    assert math.degrees(sim.x[5]) == pytest.approx(0.5 * dp.rot.gains.rot_limit_deg, abs=0.5)
    assert dp.snapshot()["rot"]["command_deg_s"] == pytest.approx(5.0)
    dp.set_joystick(0, 0, 0)                         # centred stick: stop turning
    sim.run(10.0)
    assert abs(math.degrees(sim.x[5])) < 0.5


def test_auto_position_at_speed_stops_ahead_without_turning_back():
    """Bumpless from any state: entered at 1 m/s, the setpoint is where the vessel stops."""
    sim, dp = _dp()
    dp.request_mode("joystick")
    dp.set_joystick(1.0, 0, 0)
    sim.run(8.0)
    u0, x0 = sim.x[3], sim.x[0]
    assert u0 > 0.7
    dp.set_joystick(0, 0, 0)
    dp.request_mode("auto_position")
    sim.run(2 * sim.control_period)                  # entry happens at the next control instant
    sp = dp.reference.setpoint.copy()
    assert sp[0] > x0 + 0.5                          # ahead, not at the entry point
    xs = []
    for _ in range(int(60 / sim.dt)):
        sim.step()
        xs.append(sim.x[0])
    xs = np.array(xs)
    assert xs.max() - sp[0] < 0.3                    # at most a small overshoot past the stop point
    assert abs(xs[-1] - sp[0]) < 0.1 and abs(sim.x[1] - sp[1]) < 0.1


class _BoxAllocator:
    """Attainable set |τ_i| ≤ c_i, each axis clipped on its own: the direction share is max |τ_i|/c_i."""
    def __init__(self, c):
        self.c = np.asarray(c, dtype=float)

    def allocate(self, tau):
        from types import SimpleNamespace
        return SimpleNamespace(tau=np.clip(tau, -self.c, self.c))


def test_direction_share_of_a_box_is_the_largest_axis_share():
    from sim.experiments.operator_stress import direction_share
    c = np.array([6.0, 1.5, 1.2])
    alloc = _BoxAllocator(c)
    assert direction_share(alloc, np.array([3.0, 0.3, -0.3]), c) == pytest.approx(0.5, rel=2e-3)
    assert direction_share(alloc, np.array([0.0, -3.0, 0.0]), c) == pytest.approx(2.0, rel=2e-3)
    assert direction_share(alloc, np.zeros(3), c) == 0.0


def test_direction_share_sees_sway_beside_yaw_beyond_the_attainable_set():
    """Cybership II's rudder allocation: at share s the demand τ/s is attained and 1.05 τ/s is not; a
    sway load of 62 % of the sway axis' capacity needs 70 % beside a yaw moment (11 % of the yaw axis')
    of one sense and over 100 % beside the other (training #140's environment)."""
    from sim.experiments.operator_stress import direction_share
    sim, dp = _dp()
    c = dp.capacity

    def err(t):
        return float(np.max(np.abs(dp.allocator.allocate(t).tau - t) / c))
    for t in (np.array([0.0, 0.5, 0.0]), np.array([0.0, -0.5, 0.2]), np.array([1.0, 0.2, -0.1])):
        s = direction_share(dp.allocator, t, c)
        assert err(t / s) <= 1.1e-3 * float(np.max(np.abs(t / s) / c))
        assert err(1.05 * t / s) > 0.01 * float(np.max(np.abs(t / s) / c))
    shares = {(a, b): direction_share(dp.allocator, np.array([0.0, a * 0.62 * c[1], b * 0.11 * c[2]]), c)
              for a in (1, -1) for b in (1, -1)}
    assert shares[(1, 1)] > 1.0 and shares[(-1, -1)] > 1.0
    assert shares[(1, -1)] < 0.75 and shares[(-1, 1)] < 0.75


def test_a_sway_load_beside_a_yaw_moment_is_held_or_counted_apart(scripts):
    """training #140: the sway load is about 2/3 and the yaw moment a tenth of their own axes' capacities;
    together, with the wrong sense of the moment, they need about all of the capacity in their direction
    (direction_share, tested above). It was counted apart while entering Auto position at rest moved the
    heading setpoint (docs/decisions.md, "Bumpless from any state"); holding where she is, she now passes.
    Either is a correct judgement; a judged failure is not."""
    r = scripts[("training", 1, 140)]
    assert r["pass"] or (r["exceeds"] and "in the direction of its load" in r["exceeds"]), r


def test_a_dead_reckoning_offset_winds_up_no_bias(scripts):
    """current #59: two dropouts during fast spins. The first one's 0.35 m offset, blended back through the
    observer's dynamics, used to read as 1.6 N of bias, on which the second dropout drifted 0.48 m; the
    estimate now slides back outside them (docs/decisions.md, "Dead-reckoning recovery without bias wind-up")."""
    r = scripts[("current", 1, 59)]
    assert r["pass"] and r["worst_estimate_m"] < 0.45 and r["resets"] == 0, r
