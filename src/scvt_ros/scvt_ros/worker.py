"""
The worker process of :func:`scvt_ros.aio.in_process`: one call, answered on stdout.

``python -m scvt_ros.worker <file>`` reads (fn, args, kwargs) pickled in the file (and
removes it), calls ``fn(*args, **kwargs)`` and writes (True, result) or (False, the
exception) pickled to its stdout. What the call itself prints goes to stderr, so it
cannot garble the answer.
"""
import os
import pickle
import sys


def main() -> int:
    path = sys.argv[1]
    with open(path, 'rb') as fh:
        fn, args, kwargs = pickle.load(fh)
    os.unlink(path)
    answer_fd = os.dup(1)
    os.dup2(2, 1)
    try:
        answer = (True, fn(*args, **kwargs))
    except Exception as exc:  # noqa: BLE001 - the caller gets it
        answer = (False, exc)
    with os.fdopen(answer_fd, 'wb') as out:
        pickle.dump(answer, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
