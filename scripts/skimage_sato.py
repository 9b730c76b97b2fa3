#!/usr/bin/env python3
"""Reference ridge filters for recon/tests/skimage_sato.rs: scikit-image's Sato tubeness or
Frangi vesselness.

Usage: skimage_sato.py IN.txt OUT.txt SIGMA[,SIGMA...] [sato|frangi]

IN.txt: a first line "WIDTH HEIGHT", then HEIGHT lines of WIDTH whitespace-separated floats
(row 0 first). OUT.txt: the same layout holding
skimage.filters.sato(image, sigmas=SIGMAS, black_ridges=True, mode="reflect") (the default),
or skimage.filters.frangi(image, sigmas=SIGMAS, black_ridges=True, mode="reflect") (alpha,
beta = 0.5 and gamma = None: its defaults).
Prints the scikit-image version. Exit status 3 if scikit-image is not installed.
"""

import sys

try:
    import numpy as np
    import skimage
    from skimage.filters import frangi, sato
except ImportError as exc:  # the Rust test reports this and skips (unless required)
    print(f"scikit-image unavailable: {exc}", file=sys.stderr)
    sys.exit(3)


def main() -> None:
    src, dst, sigmas = sys.argv[1], sys.argv[2], [float(s) for s in sys.argv[3].split(",")]
    with open(src) as f:
        width, height = (int(t) for t in f.readline().split())
        image = np.loadtxt(f, dtype=np.float64).reshape(height, width)
    which = sys.argv[4] if len(sys.argv) > 4 else "sato"
    if which == "frangi":
        out = frangi(image, sigmas=sigmas, black_ridges=True, mode="reflect")
    else:
        out = sato(image, sigmas=sigmas, black_ridges=True, mode="reflect")
    with open(dst, "w") as f:
        f.write(f"{width} {height}\n")
        np.savetxt(f, out, fmt="%.17g")
    print(f"scikit-image {skimage.__version__}")


if __name__ == "__main__":
    main()
