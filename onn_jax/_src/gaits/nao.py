"""NAO V5 leg geometry and pitch-joint limits (docs/gaits.md).

Lengths in metres, limits in degrees. Negative HipPitch is flexion (thigh forward),
positive KneePitch is flexion.
"""

HIP_OFFSET_Y = 0.050  # torso to hip, lateral (unused in the sagittal plane)
HIP_OFFSET_Z = 0.085  # torso to hip, downwards
THIGH = 0.100
TIBIA = 0.1029
FOOT_HEIGHT = 0.04519  # ankle above the sole

# Sole extent in front of and behind the ankle, approximate (about 16 cm in all).
FOOT_FRONT = 0.10
FOOT_BACK = 0.055

LIMITS_DEG = {
    "left_hip_pitch": (-88.0, 27.73),
    "left_knee_pitch": (-5.29, 121.04),
    "left_ankle_pitch": (-68.15, 52.86),
    "right_hip_pitch": (-88.0, 27.73),
    "right_knee_pitch": (-5.29, 121.04),
    "right_ankle_pitch": (-67.97, 53.40),
}
