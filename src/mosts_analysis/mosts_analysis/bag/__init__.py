"""
rosbag2 tooling: recording, reading, decoding and salvaging bags of any ROS 2 graph.

Pure Python (no rclpy); the recorder node is ``mosts_analysis.nodes.recorder``, the
MOSTS analysis of a bag (run, energy account, report, figures) is in ``mosts_analysis``.

- :mod:`.types`      -- Jazzy + scvt_msgs types for rosbags; definitions from a bag
- :mod:`.writer`     -- BagRecorder: rosbags Writer (MCAP + zstd / sqlite3, v9), flush
- :mod:`.storage`    -- open_bag: storage files read directly, metadata cross-checked
- :mod:`.mcap_scan`  -- tolerant MCAP scanner (truncated, unclosed, corrupt files)
- :mod:`.sqlite_read` -- rosbag2 sqlite3 files of any schema version
- :mod:`.raw`        -- the bag in memory: topics, pieces of undecoded messages
- :mod:`.fastcdr`    -- bulk decoding of fixed-layout CDR (numpy structured dtypes)
- :mod:`.decode`     -- per-topic decoding: bulk, one layout per size, or generic
- :mod:`.salvage`    -- CLI ``bag_salvage BAG``: truncated recording -> readable bag
- :mod:`.synth`      -- synthetic bags with known signals (tests, benchmark)
"""
