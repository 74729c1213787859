"""The 3-D scene viewer: ``graspfactory view`` (served on localhost) and its one-file static export.

``geometry`` (pure numpy: gripper boxes at a pose, outcome classes, colours, subsets, the TSDF surface) and
``scene`` (a stored scene as plain arrays) know nothing of the drawing library; ``viser_scene`` draws them with
viser; ``browser`` opens a page in headless Chromium (screenshots, console, requests, load time); ``cli`` is the
command. See docs/VIEWER.md.
"""
