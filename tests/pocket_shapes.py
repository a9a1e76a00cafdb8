"""Concave pockets for the escape layer's tests and docs table (issue 24, item 4).

Every pocket opens towards -x with its bottom near x = 0; the way-point is behind it at (100, 0);
the starts are in front of the mouth (x = -150) and inside the pocket (x = -40)."""
import numpy as np

from comms.obstacles import Circle, Ellipse, Rectangle

WP = np.array([100.0, 0.0])


def _arc(R, r, c, a0, a1, k):
    return [Circle((c[0] + R * np.cos(a), c[1] + R * np.sin(a)), r) for a in np.linspace(a0, a1, k)]


POCKETS = {
    "U (the old xfail)": [Rectangle((0.0, 0.0), 5.0, 45.0), Rectangle((-40.0, 40.0), 40.0, 5.0),
                          Rectangle((-40.0, -40.0), 40.0, 5.0)],
    "deeper U": [Rectangle((0.0, 0.0), 5.0, 45.0), Rectangle((-70.0, 40.0), 70.0, 5.0),
                 Rectangle((-70.0, -40.0), 70.0, 5.0)],
    "L corner": [Rectangle((0.0, 10.0), 5.0, 55.0), Rectangle((-40.0, -40.0), 40.0, 5.0)],
    "C of circles": _arc(45.0, 12.0, (-30.0, 0.0), -2.2, 2.2, 13),
    "rectangles": [Rectangle((0.0, -20.0), 5.0, 25.0), Rectangle((0.0, 20.0), 5.0, 25.0, 0.1),
                   Rectangle((-30.0, 42.0), 30.0, 5.0, 0.3), Rectangle((-30.0, -42.0), 30.0, 5.0, -0.3)],
    "ellipse+wall": [Rectangle((0.0, 0.0), 5.0, 45.0), Ellipse((-35.0, 40.0), 40.0, 8.0, 0.0),
                     Ellipse((-35.0, -40.0), 40.0, 8.0, 0.0)],
}
STARTS = np.array([[-150.0, y] for y in (-20, -8, -2, 2, 8, 20)] + [[-40.0, y] for y in (-15, -2, 2, 15)])
