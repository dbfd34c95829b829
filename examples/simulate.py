"""Virtual-time runs from Python: one experiment, a small sweep, a figure.

    .venv/bin/python examples/simulate.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import wavepeer


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "out-example")
    out.mkdir(parents=True, exist_ok=True)
    for scheme in ("proposed", "reference"):
        r = wavepeer.simulate(scheme=scheme, delay="200ms", duration=2.0)
        m = r.metrics
        print(f"{scheme:9s} coherency RMS {m['coherency_rms_m'] * 1e3:6.2f} mm, "
              f"apparent mass {m['apparent_mass_kg']:6.2f} kg, link energy min {m['link_energy_min_j']:.3g} J")
    contact = wavepeer.simulate(scenario="contact", delay="50ms")
    print("contact at 50 ms: continuous =", contact.metrics["continuous_contact"])
    table = wavepeer.sweep(delays_ns=tuple(d * 1_000_000 for d in (0, 50, 100, 200)))
    for row in table.rows:
        if row["scenario"] == "cooperative":
            print(f"  {row['scheme']:9s} {row['delay_ms']:5.0f} ms  {row['coherency_rms_m'] * 1e3:6.2f} mm")
    try:
        r.plot(out / "reference_200ms.png")
        print("figure:", out / "reference_200ms.png")
    except ImportError:
        print("matplotlib is not installed: pip install 'wavepeer[plot]' for figures")


if __name__ == "__main__":
    main()
