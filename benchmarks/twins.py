"""What the one kept fast twin saves: ``lvs.servo.stop.image_error_px`` of one period by numbers
against the same rule on arrays (the stacked path), per call.

    python benchmarks/twins.py

The stop rules call it once a period; the Sec 4 basin (``lvs analyze attraction``) runs about
a third of a million periods. ``tests/test_convergence.py`` holds the two paths equal.
"""

from __future__ import annotations

import timeit

import numpy as np

from lvs.servo.stop import image_error_px


def main(n: int = 20000) -> None:
    one = np.random.default_rng(0).normal(size=(2, 4)) * 10
    stacked = one[None]
    for name, arg in (("by numbers (2, 4)", one), ("on arrays (1, 2, 4)", stacked)):
        best = min(timeit.repeat(lambda a=arg: image_error_px(a, True), number=n, repeat=5)) / n
        print(f"image_error_px {name}: {best * 1e6:.2f} us a call")


if __name__ == "__main__":
    main()
