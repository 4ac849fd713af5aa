"""`viscover view`: a run folder (or two, side by side) as one self-contained 3D HTML page.

page.py gathers a run (metrics.json, observations.csv, the scene bundle, the trajectories from
trajectory.csv or the bag) and its replayed timeline (sim.timeline), packs the arrays into one
gzip-compressed blob, and writes the HTML with three.js (vendor/three, vendored from npm by
scripts/vendor_three.py) and the viewer (assets/viewer.js) inline. The page needs no network.
"""
