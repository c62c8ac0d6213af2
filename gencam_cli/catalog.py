"""The names the simulator knows (camera classes, physical models, scenes, motions), apart
from :mod:`simulate` so that the command line's help lists them without importing numpy."""

#: Camera classes of CONVENTIONS.md, plus two extra non-central ray sets that estimation must
#: recognise: rays of one linear complex (a helical set) and an elliptic linear congruence.
CLASSES = ("central", "central_infinite", "axial", "axial_infinite", "x_slit",
           "x_slit_infinite", "non_central", "single_ray", "central_1d", "non_central_1d",
           "central_plus_1d", "linear_complex", "elliptic_congruence")

#: The physical models that simulate each class; the first one is the default.
MODELS = {
    "central": ("pinhole",),
    "central_infinite": ("orthographic",),
    "axial": ("sphere_mirror", "stereo"),
    "axial_infinite": ("curved_pushbroom", "telecentric_scanner"),
    "x_slit": ("crossed_slits",),
    "x_slit_infinite": ("pushbroom",),
    "non_central": ("rig", "ellipsoid_mirror"),
    "single_ray": ("single_ray",),
    "central_1d": ("line_camera",),
    "non_central_1d": ("line_rig",),
    "central_plus_1d": ("pinhole_plus_line_rig",),
    "linear_complex": ("helical",),
    "elliptic_congruence": ("elliptic",),
}

#: The Table 1 classes whose rays do not see all of space: two views of them need a motion
#: that keeps their support (a planar motion; a screw about the ray for single_ray).
DEGENERATE = ("single_ray", "central_1d", "non_central_1d", "central_plus_1d")

SCENES = ("random", "planar")
MOTIONS = ("general", "translation")
RIG_PAIRS = ("any", "same", "cross")
