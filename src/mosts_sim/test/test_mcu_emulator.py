"""MCU emulator core with a fake clock: hello, watchdog bounds, acks, faults; its settings file."""
import math
import os

from mosts_driver import protocol as P
from mosts_driver.codec import FrameDecoder, FrameEncoder
from mosts_driver.conversion import Calibration
from mosts_sim.mcu.cli import DEFAULTS, load_calibration, load_settings
from mosts_sim.mcu.emulator import EmulatorOptions, KinematicPlant, make_plant, McuEmulator
import pytest

CONFIG = os.path.normpath(os.path.join(os.path.dirname(os.path.realpath(__file__)), '..', '..',
                                       '..', 'config'))


def _emu(**kw):
    opt = EmulatorOptions(telemetry_period=0.001, **kw)
    return McuEmulator(KinematicPlant(), Calibration(), opt)


def _frames(data):
    return FrameDecoder().feed(data)


def test_boot_delay_then_hello_then_telemetry():
    e = _emu(boot_delay=2.0)
    assert e.tick(1.999) == b''
    assert e.receive(FrameEncoder().encode(P.HelloRequest())[1], 1.5) == b''   # booting
    out = _frames(e.tick(2.0))
    assert isinstance(out[0].message, P.Hello) and out[0].seq == 0
    assert out[0].message.telemetry_period_us == 1000
    assert [type(f.message) for f in out[1:]] == [P.Telemetry]      # first sample at 2.0
    tel = _frames(e.tick(2.0105))
    assert len(tel) == 10 and all(isinstance(f.message, P.Telemetry) for f in tel)
    assert [f.seq for f in tel] == list(range(2, 12))
    assert tel[-1].message.mcu_time_us == 11000


def test_watchdogs_hold_and_stop_the_switch_after_their_timeouts():
    e = _emu()
    enc = FrameEncoder()
    e.tick(0.0)
    e.receive(enc.encode(P.ShiftCommand(P.ShiftMode.FORCE, 1.0))[1], 0.0)
    e.receive(enc.encode(P.PivotCommand(P.PivotDirection.TO_PIVOT))[1], 0.0)
    assert e.shift_mode == P.ShiftMode.FORCE and e.plant.shift_mode == 0
    t = 0.0
    while not e.shift_watchdog:
        t += 0.0005
        e.tick(t)
    assert P.SHIFT_COMMAND_TIMEOUT <= t <= P.SHIFT_COMMAND_TIMEOUT + 0.002
    assert e.plant.shift_mode == P.ShiftMode.HOLD and e.pivot_dir == 1    # pivot: later
    last = _frames(e.tick(t + 0.001))[-1].message
    assert last.status & P.Status.SHIFT_WATCHDOG and last.status & P.Status.SHIFT_HOLD
    while not e.pivot_watchdog:
        t += 0.0005
        e.tick(t)
    assert P.PIVOT_COMMAND_TIMEOUT <= t <= P.PIVOT_COMMAND_TIMEOUT + 0.002
    assert e.pivot_dir == 0


def test_heartbeat_does_not_extend_a_command():
    e = _emu()
    enc = FrameEncoder()
    e.tick(0.0)
    e.receive(enc.encode(P.ShiftCommand(P.ShiftMode.FORCE, 1.0))[1], 0.0)
    for k in range(1, 30):
        acks = _frames(e.receive(enc.encode(P.Heartbeat())[1], k * 0.01))
        assert isinstance(acks[0].message, P.Ack)
        e.tick(k * 0.01)
    assert e.shift_watchdog and e.shift_mode == P.ShiftMode.HOLD


def test_ack_on_request_and_refusal_of_non_finite_force():
    e = _emu()
    enc = FrameEncoder()
    e.tick(0.0)
    seq, data = enc.encode(P.ShiftCommand(P.ShiftMode.HOLD, 0.0, P.FLAG_ACK_REQUEST))
    ack = _frames(e.receive(data, 0.001))[0].message
    assert ack == P.Ack(seq, P.MsgType.SHIFT_COMMAND, P.AckResult.OK)
    assert _frames(e.receive(enc.encode(P.ShiftCommand(0, 1.0))[1], 0.002)) == []  # no request
    seq, data = enc.encode(P.ShiftCommand(P.ShiftMode.FORCE, math.nan))
    ack = _frames(e.receive(data, 0.003))[0].message
    assert ack.acked_sequence == seq and ack.result == P.AckResult.REJECTED_RANGE
    assert e.shift_mode == P.ShiftMode.HOLD and e.faults & P.Fault.COMMAND_REJECTED


def test_fault_knobs_are_exact():
    e = _emu()
    e.tick(0.0)
    e.drop(3)
    e.flip(2)
    e.garbage(2)
    dec = FrameDecoder()
    got = []
    for k in range(1, 11):
        got += dec.feed(e.tick(k * 0.01 + 0.0005))
    seqs = [f.seq for f in got]
    assert len(got) == 100 - 3 - 2
    assert dec.stats.crc_errors + dec.stats.decode_errors == 2
    assert dec.stats.overflows == 2
    assert seqs[0] == 2 + 5 and seqs[-1] == 101
    assert e.injected['dropped'] == 3 and e.injected['flipped'] == 2


def test_stall_and_reset():
    e = _emu()
    e.tick(0.0)
    e.tick(0.01)
    e.stall(0.1, now=0.01)
    assert e.tick(0.05) == b'' and e.tick(0.1) == b''
    frames = _frames(e.tick(0.111))
    assert len(frames) >= 1
    # hung, its timer ran on: the last frame is stamped as if it never hung (within a
    # period; stopped with the hang, the clock would read ~23 ms)
    last = [f for f in frames if hasattr(f.message, 'mcu_time_us')][-1].message
    assert abs(last.mcu_time_us - 112000) <= 1000
    old = e.boot_id
    e.reset(boot_delay=0.5, now=0.2)
    assert e.tick(0.6) == b''
    out = _frames(e.tick(0.7))
    assert isinstance(out[0].message, P.Hello) and out[0].message.boot_id != old
    assert out[0].seq == 0


def test_a_descheduled_emulator_skips_time_beyond_max_catch_up():
    """
    After a 100 ms gap the emulator runs at most max_catch_up plant steps (frames).

    The rest of the gap is skipped, not run open loop, and is counted.
    """
    e = _emu(max_catch_up=3)
    e.tick(0.0)
    frames = _frames(e.tick(0.010))               # 10 ms late: only 3 steps
    assert len(frames) == 3
    t_plant = e.plant.t
    assert t_plant == pytest.approx(0.004)         # the step at 0.0, then 3
    assert e.stats()['skips'] == 1
    assert e.stats()['skipped_time'] == pytest.approx(0.007)
    frames = _frames(e.tick(0.011))               # on time again: one step per period
    assert len(frames) == 1 and e.plant.t == pytest.approx(t_plant + 0.001)
    # the plant paused, the MCU clock did not: it runs on with the host's, as without
    # the gap (the frame at t = k ms carries (k + 1) ms), so the driver's stamps stay
    # on the host clock (a clock that lagged made every later state look stale)
    assert frames[-1].message.mcu_time_us == 12000
    big = _emu()                                   # default 50: a 30 ms gap runs in full
    big.tick(0.0)
    assert len(_frames(big.tick(0.0305))) == 30 and big.stats()['skips'] == 0


def test_simulated_plant_counts_match_calibration():
    plant = make_plant('sim')          # scvt_core.plant.Plant at its defaults
    cal = Calibration()
    e = McuEmulator(plant, cal, EmulatorOptions(telemetry_period=0.001))
    dec = FrameDecoder()
    dec.feed(e.tick(0.0))
    first = dec.feed(e.tick(0.001))[0].message
    a0 = plant.plant.state.input_angle
    frames = []
    for k in range(2, 200, 10):
        frames += dec.feed(e.tick(k * 0.001))
    last = frames[-1].message
    s = plant.plant.state
    assert cal.input_angle(last.input_counts - first.input_counts) == pytest.approx(
        s.input_angle - a0, abs=2 * 3.15 / 2000)
    assert cal.motor_voltage(last.motor_voltage_adc) == pytest.approx(s.armature_voltage,
                                                                      abs=1e-3)
    assert cal.motor_current(last.motor_current_adc) == pytest.approx(s.armature_current,
                                                                      abs=4e-3)
    assert cal.variator_angle(last.variator_raw) == pytest.approx(s.variator_angle, abs=4e-4)


def test_delay_keeps_order_and_loses_nothing():
    e = _emu()
    e.tick(0.0)
    e.delay(0.05, 0.3, now=0.0)
    dec = FrameDecoder()
    seqs = []
    t = 0.0
    while t < 0.6:
        t += 0.002
        seqs += [f.seq for f in dec.feed(e.tick(t))]
        if t < 0.05:
            assert seqs == []
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert len(seqs) >= 590


def test_settings_file_and_overrides(tmp_path):
    conf = load_settings(os.path.join(CONFIG, 'mcu_emulator.yaml'),
                         {'port': '/tmp/x', 'boot_delay': None})
    assert conf['port'] == '/tmp/x' and conf['telemetry_rate'] == 1000.0   # 1 kHz
    assert set(conf) == set(DEFAULTS)
    assert load_calibration(os.path.join(CONFIG, 'driver.yaml')) == Calibration()
    bad = tmp_path / 'bad.yaml'
    for text, words in (('mcu_emulator: {ros__parameters: {telemetry_rat: 5}}', 'unknown'),
                        ('mcu_emulator: {ros__parameters: {seed: 1.5}}', 'seed'),
                        ('mcu_emulator: {ros__parameters: {telemetry_rate: 100000.0}}', 'outside'),
                        ('mcu_emulator: {ros__parameters: {plant: real}}', 'plant'),
                        ('other: {}', "no 'mcu_emulator: ros__parameters:'"),
                        ('mcu_emulator: [', 'not valid YAML')):
        bad.write_text(text)
        with pytest.raises(ValueError, match=words):
            load_settings(str(bad), {})
    with pytest.raises(ValueError, match='cannot read'):
        load_settings(str(tmp_path / 'missing.yaml'), {})
    bad.write_text('driver: {ros__parameters: {calibration: {left_sign: 0.5}}}')
    with pytest.raises(ValueError, match='left_sign'):
        load_calibration(str(bad))
