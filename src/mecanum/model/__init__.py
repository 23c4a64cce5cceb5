"""The blocks of the paper's Fig. 3 as typed, frozen objects (numpy; numba only through the kernel).

kinematics (the robot), profiles (1-D motion profiles), missions (the nominal plan), reference,
control, estimation, sensors (and obstacles), metrics (Table 2, on-time). Units: m, s, rad.
"""
