"""The alternatives beside the lecture: time-optimal (TOPPRA), jerk-limited (Ruckig), and a
CasADi minimum-time certificate."""
