"""Bags of MOSTS runs: recording, reading, the energy account, salvage (issue 7).

Pure Python (no rclpy) except the recorder node in ``mosts_analysis.nodes.recorder``.

- :mod:`.types`      -- Jazzy + scvt_msgs types for rosbags; definitions from a bag
- :mod:`.recorder`   -- BagRecorder: rosbags Writer (MCAP + zstd / sqlite3, v9), flush
- :mod:`.storage`    -- storage files read directly (tolerant MCAP scanner, sqlite3)
- :mod:`.fastcdr`    -- bulk decoding of fixed-layout CDR (numpy structured dtypes)
- :mod:`.decode`     -- per-topic decoding: bulk, one layout per size, or generic
- :mod:`.run`        -- the series of one run from a bag
- :mod:`.account`    -- the energy account (whole run, per segment, baseline, Table 3)
- :mod:`.figures`    -- PNG figures in the form of the paper's Figs. 13-16
- :mod:`.energy_report` -- CLI ``energy_report BAG``
- :mod:`.salvage`    -- CLI ``bag_salvage BAG``: truncated recording -> readable bag
- :mod:`.synth`      -- synthetic bags with known signals (tests, benchmark)
"""
