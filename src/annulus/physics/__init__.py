"""Flight physics: the 6-DOF simulator, the paper's closed form, and the effects of WORLD.md."""
