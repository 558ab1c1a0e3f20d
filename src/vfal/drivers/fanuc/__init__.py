"""FANUC controller interfaces: Stream Motion (J519) for 125 Hz servoing, RMI for setup."""
