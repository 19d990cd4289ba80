"""ipsdem: compaction of granular aggregates by intergranular pressure solution (DEM).

Implements the model of van den Ende, Marketos, Niemeijer & Spiers (2018),
J. Geophys. Res. Solid Earth, doi:10.1002/2017JB014440.
"""

__version__ = "0.7.4"

__all__ = ["__version__", "read_results"]


def __getattr__(name: str):
    # read_results on first use: importing the package (as ``ipsdem --help`` does) then
    # costs neither h5py nor numba (whose kernels' decorators come from ipsdem.engine.jit,
    # which installs the kernel cache's stamped locators first)
    if name == "read_results":
        from ipsdem.io.results import read_results

        return read_results
    raise AttributeError(f"module 'ipsdem' has no attribute {name!r}")
