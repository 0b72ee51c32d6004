# recorder node (scvt_control/recorder): what to record and how.
recorder:
  ros__parameters:
    # output (bag directory to create; default bags/mosts_<UTC time> in the working
    # directory) is per run, so it is NOT set here: a node-specific entry of a params
    # file takes precedence over a command-line `-p output:=...` (wildcard) in rcl.
    # Everything the energy account (energy_report) and the paper's figures need.
    topics:
      - scvt/state
      - motor/state
      - pivot_switch/state
      - odom
      - joint_states
      - scvt/shift_command
      - scvt/shift_reference
      - shift_controller/status
      - mission/state
      - pivot_sequencer/state
      - /diagnostics
    all_topics: false
    # MCAP with zstd chunk compression (Foxglove, PlotJuggler, mcap, rosbags read it);
    # sqlite3 is the alternative (no storage compression in rosbags' writer).
    storage: mcap
    compression: zstd
    # A SIGKILL loses at most this much: the pending chunk is written every period.
    # 1 s keeps chunks at ~0.1-0.5 MiB at the graph's rates (good compression).
    flush_period: 1.0
    # Keep-last depth per subscription: 1 s of a 1 kHz stream, so flushing a chunk
    # (a few ms) never overflows the queue.
    queue_depth: 1000
    discovery_period: 0.1
