"""The four (d,q) velocity components of the two modes, in the order of every 4-vector
(paper eq. 5: x(t) = X_d sin(wt) + X_q cos(wt) per mode; B = bending, L = longitudinal).
No imports: the data format builds its column names from it."""

COMPONENTS: tuple[str, ...] = ("bd", "bq", "ld", "lq")
