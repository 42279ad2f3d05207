"""Camera-side vision for the TA-40 wrist stereo pair: image formation and image processing.

Layer rule: modules here import only NumPy, SciPy, OpenCV, the standard library and
``ta40_task.errors`` / ``ta40_task.kinematics`` / ``ta40_task.vision``; never PyBullet, so that
everything here runs on real camera frames as well as on simulated ones.

Modules:
    underwater: Degrades clean renders with a depth-aware underwater image formation model
        (attenuation, lamp falloff, backscatter, forward scatter, marine snow, sensor noise).
    image_health: Cheap checks of a camera frame (black, frozen, level, contrast), with which a
        controller notices camera faults.
"""
