"""FANUC Stream Motion (option J519): packets, unit conversion and a 125 Hz client."""
