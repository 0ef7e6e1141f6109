"""Make tests/data/bias/<scene>.npz: the images test_bias.py grades (run from the repo root:
`python tests/data/make_bias_fixtures.py`, about 6 minutes on one core).

Every image is rendered by tests/service/bias_pt.py, the small numpy path tracer whose bugs are
flags: the reference (REFERENCE_SPP, with its per-pixel variance of the mean), correct renders
at 4, 16 and 256 spp, and each of the six wrong renderers at WRONG_SPP (a student's final
render). Seeds are fixed, so rerunning this script rewrites the same bits.
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from tests.service import bias_pt  # noqa: E402

SIZE = 32
REFERENCE_SPP = 8192
CORRECT_SPP = (4, 16, 256)
WRONG_SPP = 1024
REFERENCE_SEED = 1000
CORRECT_SEED = 1
WRONG_SEED = 7
OUT = Path(__file__).resolve().parent / "bias"


def make(scene: str) -> dict[str, np.ndarray]:
    arrays = {}
    mean, var = bias_pt.render(scene, SIZE, SIZE, REFERENCE_SPP, REFERENCE_SEED)
    arrays["reference"], arrays["reference_variance"] = mean, var
    for spp in CORRECT_SPP:
        arrays[f"correct_{spp}"], arrays[f"correct_{spp}_variance"] = bias_pt.render(
            scene, SIZE, SIZE, spp, CORRECT_SEED + spp)
    for bug in bias_pt.BUGS:
        arrays[bug], _ = bias_pt.render(scene, SIZE, SIZE, WRONG_SPP, WRONG_SEED, bugs=(bug,))
    return {k: v.astype(np.float32) for k, v in arrays.items()}


if __name__ == "__main__":
    OUT.mkdir(exist_ok=True)
    for name in sys.argv[1:] or bias_pt.SCENES:
        np.savez_compressed(OUT / f"{name}.npz", reference_spp=REFERENCE_SPP, **make(name))
        print(f"wrote {OUT / name}.npz", flush=True)
