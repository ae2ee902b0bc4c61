"""The physics: the sponge body, the press scene, the force-controlled press and its labels."""
