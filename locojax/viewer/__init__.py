"""A walk viewer in the browser: one self-contained HTML file per scene.

`write_html` takes one or more walks (`locojax.io.Motion`), computes their joint
positions in Python (forward kinematics, metres, rounded to the millimetre) and writes a
single HTML file that embeds them with a small canvas renderer (``viewer.js``, no
framework, no network access): skeletons in 3D perspective over a ground grid, the root
path, footprints where the feet are planted (`locojax.locomotion.foot_contacts`),
play/pause, a time slider, a speed control and an orbiting camera. Open it in any
browser.

Conventions as in `locojax.io`: y up, ground plane (x, z), metres in the page.
"""

from ._html import scene_data as scene_data
from ._html import write_html as write_html
