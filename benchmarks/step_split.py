"""Where one time step goes: the pair pass against the whole step, on the benchmark packing.

    python benchmarks/step_split.py [--threads 1] [--steps 500] [--repeat 3] [--tile K]

The pair pass (``engine._pair_pass``, the compiled variant the step uses) is
called on its own, on copies of the state's history so that the state is not
disturbed, and timed against whole steps of the same state in the same
round; the rest (the particle pass, walls, integration, the servo) is the
difference.  Pressure solution is on, as in ``throughput.py``.  Prints, per
round, the time per step, the pair pass's share, ns per pair and ns per
sphere for the rest (both times the number of threads: core time).  ``--tile K``
measures a K x K periodic tiling of the packing instead (as ``scaling.py``
builds its large systems).
"""

from __future__ import annotations

import argparse
import time

from common import make_state, reference_packing, set_threads, tile


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=500, help="steps (and pair passes) per round")
    ap.add_argument("--repeat", type=int, default=3, help="rounds")
    ap.add_argument("--tile", type=int, default=1, help="K: a K x K tiling of the packing")
    args = ap.parse_args()

    from ipsdem import engine
    from ipsdem.params import DT, KN, KS, LATERAL, LATERAL_PERIODIC, LX, LY, MAX_OVERLAP, MU
    from ipsdem.params import PS_C, PS_LAW, PS_UPDATE, PS_UPDATE_IMPLICIT, PS_Z
    from ipsdem.params import CONTACT_POINT, CONTACT_RADIUS, ROTATE_RESCALE, ROTATION

    set_threads(args.threads)
    packing = reference_packing(quiet=True)
    if args.tile > 1:
        packing = tile(packing, args.tile, args.tile)
    st = make_state(packing, pressure_solution=True)
    st.advance(200)
    st.rebuild()
    st.advance(5)
    hs, pF, pti, ptj = st._pair_components()
    par, box = st.par, st.box
    loop = engine.kernel(st.n)
    pair_pass = (engine._pair_pass_parallel if loop is engine.advance_parallel
                 else engine._pair_pass_serial)
    call = (st.pi, st.pj, st.packed, st._gather_buffer(loop).copy(), hs.copy(), st.hd.copy(),
            pF.copy(), pti.copy(), ptj.copy(), st.pfn.copy(), st.parea.copy(), par[KN], par[KS],
            par[MU], int(par[PS_LAW]), par[PS_C], par[PS_Z], par[DT],
            int(par[ROTATION]) == ROTATE_RESCALE, int(par[PS_UPDATE]) == PS_UPDATE_IMPLICIT,
            int(par[CONTACT_POINT]) == CONTACT_RADIUS,
            int(box[LATERAL]) == LATERAL_PERIODIC, box[LX], box[LY], False, False,
            par[MAX_OVERLAP])
    pair_pass(*call)
    npair = st.pj.shape[0]
    print(f"{st.n} spheres, {npair} pairs ({npair / st.n:.2f} a sphere), {args.threads} "
          f"thread(s), loop {loop.py_func.__name__}")
    for rnd in range(args.repeat):
        t0 = time.perf_counter()
        for _ in range(args.steps):
            pair_pass(*call)
        tp = (time.perf_counter() - t0) / args.steps
        t0 = time.perf_counter()
        st.advance(args.steps)
        tt = (time.perf_counter() - t0) / args.steps
        print(f"round {rnd + 1}: step {tt * 1e6:.0f} us; pair pass {tp * 1e6:.0f} us "
              f"({tp / tt * 100:.0f} %), {tp / npair * 1e9 * args.threads:.1f} ns per pair; "
              f"the rest {(tt - tp) / st.n * 1e9 * args.threads:.1f} ns per sphere")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
