"""One-off: the segment certifier of an earlier build against this one, on the segments
that plan() asks about (the shipped 1 cm set, the committed planning queries).

    python docs/results/certifier/compare.py OLD_NATIVE_SO [RUNS]

OLD_NATIVE_SO: ``_native`` built from an earlier ``_native_certify.h`` with this
checkout's other C sources (the packing must match), e.g.::

    mkdir old && cp sca_gym/boundary/_native*.[ch] old/
    git show f5b31ad~1:sca_gym/boundary/_native_certify.h > old/_native_certify.h
    gcc -O3 -ffp-contract=fast -fno-math-errno -fPIC -shared -pthread \\
        -I$(python -c "import numpy; print(numpy.get_include())") \\
        -I$(python -c "import sysconfig; print(sysconfig.get_paths()['include'])") \\
        old/_native.c -o old/_native$(python3-config --extension-suffix)

RUNS plans per query (RRTConnect, solve and simplification) record every segment the
motion validator certifies; both certifiers then check that same list, in alternating
rounds. Prints per preset the segments, the pieces per segment and the time per
segment of each, whether they agree on every segment, and the ratio.
"""
import importlib.util
import sys
import time

import numpy as np
from ompl import util as ou
from sca_gym.planners import JointSpaceProblem, LearnedValidity, plan
from sca_gym.planners.queries import load_queries

from sca_gym import Boundary, ICub


def _module(path: str):
    spec = importlib.util.spec_from_file_location("sca_gym.boundary._native", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    ou.setLogLevel(ou.LOG_WARN)
    from sca_gym.boundary import native

    # this checkout's first: loaded after the old module, the package's import of
    # _native returned the old module's functions (both compared the old certifier)
    new = native.certifier()
    old = _module(sys.argv[1]).certify
    assert old is not new
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    robot = ICub()
    boundary = Boundary.load(robot=robot)
    calls: dict[str, list] = {}
    for query in load_queries()["queries"]:
        problem = JointSpaceProblem(robot, query["preset"])
        a, b = np.array(query["start"]), np.array(query["goal"])
        log = calls.setdefault(query["preset"], [])
        for _ in range(runs):
            validity = LearnedValidity(problem, boundary)

            def logged(*args, log=log):
                log.append(args)
                return new(*args)

            validity.certifier.native = logged
            plan(problem, a, b, validity, time_limit=5.0)
    print(f"{'preset':<11}{'segments':>9}{'':>8}{'pieces/segment':>16}{'us/segment':>12}")
    for preset, log in calls.items():
        times = {"before": [], "after": []}
        results = {}
        for _ in range(3):
            for name, certify in (("before", old), ("after", new)):
                t = time.perf_counter()
                results[name] = [certify(*args) for args in log]
                times[name].append((time.perf_counter() - t) / len(log) * 1e6)
        for name in ("before", "after"):
            pieces = np.mean([e for _, e in results[name]])
            print(f"{preset:<11}{len(log):>9}{name:>8}{pieces:>16.1f}"
                  f"{np.median(times[name]):>12.1f}")
        same = [v for v, _ in results["before"]] == [v for v, _ in results["after"]]
        ratio = np.median(times["after"]) / np.median(times["before"])
        print(f"{preset:<11}{'':>9}{'ratio':>8}{'':>16}{ratio:>12.2f}  same answers: {same}")


if __name__ == "__main__":
    main()
