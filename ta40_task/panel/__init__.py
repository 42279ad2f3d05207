"""The panel's CAD: face texture, receptacle geometry and interface frames (no simulator).

Both the simulator (to build the site) and the controller (to localise and to plan) use it, so
it lives outside ``ta40_task/sim``.
"""
