"""Write ``scenes/sky.exr``: the ``sunsky`` scene's sky and sun (its defaults) baked into
the 512 x 256 latitude-longitude environment map that ``scenes/sky.xml`` renders
(:func:`brdfkit.scenes.bake_environment` at its defaults: 8 x 8 directions per pixel;
pixels of 0.7 degrees, about the sun's 0.53).  ``tests/test_scenes.py`` bakes it again and compares.

Usage: .venv/bin/python scripts/bake_sky.py [OUT.exr]
"""

import os
import sys

import brdfkit
from brdfkit import scenes
from brdfkit.render import write_exr


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    out = argv[0] if argv else os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                            "..", "scenes", "sky.exr")
    brdfkit.set_variant("llvm_ad_rgb")
    image = scenes.bake_environment("sunsky")
    write_exr(out, image, small=True)
    print(f"wrote {out}: {image.shape[1]} x {image.shape[0]}")


if __name__ == "__main__":
    main()
