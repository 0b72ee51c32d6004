"""Hardware in the loop: the paper's mission through mosts_driver's driver and the MCU
emulator (the plant model behind the serial protocol, on a pseudo-terminal), in real
time, no simulated clock: the graph a robot runs, with the emulator in the robot's
place.

One run for the whole module. The targets: the mission succeeds, ends within 2 % of the
20 m path of the plan's end pose, with the MOSTS energy counted back within 5 % of the
batch reference (mosts_sim.batch, the same cores in one process), and every process
ends cleanly on SIGINT.
"""
import math

from e2e_support import mission_fixture, uncovered_segments, wrap


hil_run = mission_fixture('hil', use_sim_time=False, name='hil_run')


def test_hil_mission_succeeds(hil_run):
    o = hil_run.outcome
    assert o is not None and o.finished, 'no result from follow_mission\n' + hil_run.logs
    assert o.success, f'{o.message}\n{hil_run.logs}'


def test_hil_final_pose_is_the_plans_end_within_2_percent(hil_run, paper_plan):
    x, y, yaw = hil_run.final_pose()
    px, py, pyaw = paper_plan.pose
    err = math.hypot(x - px, y - py)
    print(f'HIL final pose ({x:.3f}, {y:.3f}, {math.degrees(yaw):.2f} deg), plan ({px:.3f}, '
          f'{py:.3f}, {math.degrees(pyaw):.2f} deg): {err:.3f} m = '
          f'{100 * err / paper_plan.length:.2f} % of {paper_plan.length:.1f} m, heading '
          f'{math.degrees(abs(wrap(yaw - pyaw))):.2f} deg')
    assert err <= 0.02 * paper_plan.length


def test_hil_energy_counted_back_matches_the_batch(hil_run, batch_reference):
    rows = hil_run.mission_rows()
    assert len(rows) == 1, [(r['number'], r['end']) for r in rows]
    assert not uncovered_segments(hil_run.report), \
        ('the bag misses part of the mission', uncovered_segments(hil_run.report))
    e, ref = rows[0]['energy_at_start_speed'], batch_reference.energy_counted_back
    print(f"HIL MOSTS energy counted back {e:.1f} J (raw {rows[0]['energy']:.1f} J), batch "
          f'{ref:.1f} J ({100 * (e - ref) / ref:+.2f} %)')
    assert abs(e - ref) <= 0.05 * ref


def test_hil_every_process_exits_cleanly_on_sigint(hil_run):
    print('exit codes', hil_run.codes)
    # the driver and the shift controller share the control_host process (compose:=true)
    assert set(hil_run.codes) >= {'control_host', 'mcu_emulator'}, hil_run.codes
    assert all(c == 0 for c in hil_run.codes.values()), (hil_run.codes, hil_run.logs)
    assert not hil_run.tracebacks, (hil_run.tracebacks, hil_run.logs)
