"""puma_cosim.study.png: the files decode to the pixels written, with their text."""
import io

import numpy as np
import pytest
from PIL import Image

from puma_cosim.study import png


@pytest.mark.parametrize("shape", [(1, 1), (7, 3), (480, 840)])
def test_a_written_png_decodes_to_the_same_pixels_and_text(shape):
    rgb = np.random.default_rng(1).integers(0, 256, (*shape, 3), dtype=np.uint8)
    rgb[: shape[0] // 2] = 255                            # plain background, as in a figure
    with Image.open(io.BytesIO(png.encode(rgb, {"Software": "puma-cosim"}))) as image:
        assert image.mode == "RGB" and image.size == (shape[1], shape[0])
        assert np.array_equal(np.asarray(image), rgb)
        assert image.info["Software"] == "puma-cosim"


def test_only_rgb_pixels_are_taken():
    with pytest.raises(ValueError, match="RGB"):
        png.encode(np.zeros((2, 2, 4), dtype=np.uint8))
