"""One-off: the installed native kernel against the one of an earlier commit, side by
side in one process (Gamma + gradient of the ten submodels, one posture, float32).

    python docs/results/kernel-once/ab.py REV [--rounds N]

builds REV's ``sca_gym/boundary/_native*`` with REV's setup.py into a temporary folder,
loads it beside the installed module, and times, interleaved round by round over the
same 64 postures: REV's ``gamma(q, params, ints, True)``; the installed ``gamma`` (the
packing checked on every call); the installed ``Kernel(params, ints)`` (checked once);
and ``Boundary.gamma_and_grad``, the documented call. Prints medians and ratios to REV.
It also checks that all of them give the same values, bit for bit.
"""

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import timeit

import numpy as np

from sca_gym import Boundary
from sca_gym.boundary import _native
from sca_gym.robot import ICub

ap = argparse.ArgumentParser()
ap.add_argument("rev")
ap.add_argument("--rounds", type=int, default=40)
ap.add_argument("--margin", default="1cm")
args = ap.parse_args()
root = subprocess.check_output(["git", "rev-parse", "--show-toplevel"], text=True).strip()
tmp = tempfile.mkdtemp()
files = subprocess.check_output(["git", "-C", root, "ls-tree", "--name-only", args.rev,
                                 "sca_gym/boundary/"], text=True).split()
os.makedirs(os.path.join(tmp, "sca_gym", "boundary"))
for f in ["setup.py", *(f for f in files if os.path.basename(f).startswith("_native"))]:
    with open(os.path.join(tmp, f), "w") as fh:
        fh.write(subprocess.check_output(["git", "-C", root, "show", f"{args.rev}:{f}"],
                                         text=True))
subprocess.check_call([sys.executable, "setup.py", "-q", "build_ext", "--build-lib",
                       os.path.join(tmp, "out")], cwd=tmp, stdout=subprocess.DEVNULL)
so = next(os.path.join(d, f) for d, _, fs in os.walk(os.path.join(tmp, "out")) for f in fs
          if f.endswith(".so"))
spec = importlib.util.spec_from_file_location("old._native", so)
old = importlib.util.module_from_spec(spec)
spec.loader.exec_module(old)

b = Boundary.load(margin=args.margin)
params, ints = b.packed
qs = ICub().sample(64, 0).astype(np.float32)
kernel = _native.Kernel(params, ints)
cases = {f"{args.rev} gamma": lambda q: old.gamma(q, params, ints, True),
         "gamma (checked per call)": lambda q: _native.gamma(q, params, ints, True),
         "Kernel (checked once)": lambda q: kernel(q, True),
         "Boundary.gamma_and_grad": b.gamma_and_grad}
ref = [old.gamma(q, params, ints, True) for q in qs]
for name, f in cases.items():
    for q, (g, d) in zip(qs, ref, strict=True):
        got = f(q)
        assert np.array_equal(got[0], g) and np.array_equal(got[1], d), name
times = {n: [] for n in cases}
for _ in range(args.rounds):
    for n, f in cases.items():
        times[n].append(timeit.timeit(lambda f=f: [f(q) for q in qs], number=20)
                        / 20 / len(qs) * 1e6)
base = np.array(times[f"{args.rev} gamma"])
print(f"{args.margin} set, {args.rounds} interleaved rounds of 20 x 64 postures; "
      "same values bit for bit")
for n, t in times.items():
    t = np.array(t)
    print(f"{n:28s} median {np.median(t):6.2f} us   ratio to {args.rev} "
          f"{np.median(t / base):.3f}")
