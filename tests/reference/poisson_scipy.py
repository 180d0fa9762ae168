"""The reference for `symlight bench`'s Poisson timing: scipy's DCT-based Neumann Poisson solve
(pocketfft, 2 workers, f64) of the same smooth field, reconstructed from div(grad f).

usage: python poisson_scipy.py WIDTH HEIGHT RUNS   → prints {"seconds": median, "relative_error": e}
"""

import json
import sys
import time

import numpy as np
from scipy import fft


def main(width, height, runs):
    y, x = np.mgrid[0:height, 0:width]
    x = x / width
    y = y / height
    f = (0.5 + 0.3 * np.sin(6.0 * x) * np.cos(4.0 * y) + 0.1 * x * y).astype(np.float32).astype(np.float64)
    gx = np.zeros_like(f)
    gy = np.zeros_like(f)
    gx[:, :-1] = f[:, 1:] - f[:, :-1]
    gy[:-1, :] = f[1:, :] - f[:-1, :]
    div = gx.copy()
    div[:, 1:] -= gx[:, :-1]
    div += gy
    div[1:, :] -= gy[:-1, :]
    lx = 2.0 * np.cos(np.pi * np.arange(width) / width) - 2.0
    ly = 2.0 * np.cos(np.pi * np.arange(height) / height) - 2.0
    eigen = ly[:, None] + lx[None, :]
    eigen[0, 0] = 1.0
    mean = f.mean()

    def solve():
        spectrum = fft.dctn(div, type=2, norm="ortho", workers=2)
        spectrum /= eigen
        spectrum[0, 0] = 0.0
        return fft.idctn(spectrum, type=2, norm="ortho", workers=2) + mean

    out = solve()
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        out = solve()
        times.append(time.perf_counter() - start)
    error = np.linalg.norm(out - f) / np.linalg.norm(f)
    print(json.dumps({"seconds": sorted(times)[len(times) // 2], "relative_error": error}))


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
