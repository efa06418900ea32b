"""Vehicle side: heave dynamics, disturbance, thruster and pressure sensor (I/O-free core)."""
