"""MuJoCo models of the rig and the Dynamixel twin."""
