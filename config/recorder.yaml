# recorder node (mosts_analysis): how to record. What to record is the graph contract's
# list (scvt_core.interfaces.recorded_topics: everything the energy account and the
# paper's figures need); `topics` here or on the command line replaces it.
/**/recorder:
  ros__parameters:
    # output (the bag directory to create; default bags/mosts_<UTC time> in the working
    # directory) is per run: the launch file's `bag` argument sets it.
    all_topics: false
    # MCAP with zstd chunk compression (Foxglove, PlotJuggler, mcap, rosbags read it);
    # sqlite3 is the alternative (no storage compression in rosbags' writer).
    storage: mcap
    compression: zstd
    # A SIGKILL loses at most this much: the pending chunk is written every period.
    # 1 s keeps chunks at ~0.1-0.5 MiB at the graph's rates (good compression).
    flush_period: 1.0
    # Keep-last depth per subscription: 1 s of the 250 Hz streams, so writing a chunk
    # (a few ms) never overflows a queue.
    queue_depth: 250
    discovery_period: 0.1
