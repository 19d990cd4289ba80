"""Normal contact force."""

from ipsdem.engine.jit import njit


@njit(cache=True, inline="always")
def linear_normal_force(kn: float, overlap: float, dissolved: float) -> float:
    """Linear spring on the elastic overlap, no tension.

    ``Fn = kn * (dx - delta)`` clipped at zero (paper section 3.1, docs/model.md
    2.2): ``overlap`` is the total overlap ``dx``, ``dissolved`` the
    dissolved (non-elastic) overlap ``delta`` of the contact.
    """
    elastic = overlap - dissolved
    if elastic > 0.0:
        return kn * elastic
    return 0.0
