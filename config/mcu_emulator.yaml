# mosts_sim/mcu_emulator: the robot's microcontroller on a pseudo-terminal
# (mosts_sim.mcu). Read with PyYAML by
#   mcu_emulator --config config/mcu_emulator.yaml   (command-line options override)
# Unknown keys are refused. The sensor calibration is NOT here: the emulator inverts the
# driver's table in config/driver.yaml (--driver-config), so both ends share one.
mcu_emulator:
  ros__parameters:
    port: /tmp/mosts_mcu              # symlink to the pty slave (the driver's `port`)
    control: ''                       # Unix datagram control socket for fault knobs
    # [Hz] as the real MCU (PROTOCOL.md): the MCU samples fast and sends raw counts,
    # the host filters (the driver's velocity filter runs on every frame)
    telemetry_rate: 1000.0
    protocol_version: 1
    firmware_version: 256             # 1.0 (major << 8 | minor)
    boot_delay: 0.0                   # [s] silent time before the HELLO (USB reset ~2 s)
    encoder_offset: 0                 # counts added to all encoders (int32 wrap tests)
    plant: sim                        # sim = scvt_core.plant.Plant, kinematic = constant speeds
    seed: 1
    # plant steps run at most per loop after the emulator process was descheduled; the
    # rest of the missed time is skipped (the emulated world pauses, a real MCU never
    # stalls) instead of run in one open-loop burst on the last command. [1, 10000]
    max_catch_up: 50
