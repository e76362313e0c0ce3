"""V2X codec benchmark: encode/decode time of a 16-object SDSM and the bandwidth of each
content level, next to the OmniV2X paper's figures (1408 B/s assumed, 4231 B/s JSON).

    python benchmarks/v2x_codec.py            # 2000 repetitions per figure
    python benchmarks/v2x_codec.py --quick    # 200 repetitions (under a minute)
    python benchmarks/v2x_codec.py --json     # the last line is one JSON object

Times: median of ``--repeat`` single calls on this machine, per message:
``encode`` = SI objects -> validated J2735 value -> UPER MessageFrame;
``decode`` = MessageFrame -> validated J2735 value -> SI objects;
``asn1tools`` = the bare asn1tools UPER encode/decode of the same value (the floor).
Bytes are the J2735 MessageFrame; the IEEE 1609.2 security envelope and the lower
layers are not counted.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

from coopdrive.v2x import codec
from coopdrive.v2x.samples import sample_sdsm
from coopdrive.v2x.sdsm import CONTENT_LEVELS, decode_sdsm, encode_sdsm, sdsm_to_j2735

PAPER_ASSUMED_BPS = 1408  # [B/s] 16 objects x 44 B x 2 Hz
PAPER_MEASURED_JSON_BPS = 4231  # [B/s] measured as JSON in the paper
NOT_COUNTED = "IEEE 1609.2 security envelope and lower layers not counted"


def _median_ms(fn, repeat: int) -> float:
    fn()  # warm-up: compiles the modules once per process
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def run(objects: int, rate_hz: float, repeat: int) -> dict:
    msg = sample_sdsm(objects)
    rows = []
    for content in CONTENT_LEVELS:
        value = sdsm_to_j2735(msg, content)
        frame = encode_sdsm(msg, content)
        payload = codec.unwrap(frame)[1]
        spec = codec.uper()
        rows.append({
            "content": content,
            "uper_bytes": len(frame),
            "uper_bytes_per_s": len(frame) * rate_hz,
            "json_bytes": codec.json_bytes("sdsm", value),
            "json_bytes_per_s": codec.json_bytes("sdsm", value) * rate_hz,
            "vs_paper_assumed": len(frame) * rate_hz / PAPER_ASSUMED_BPS,
            "encode_ms": _median_ms(lambda: encode_sdsm(msg, content), repeat),
            "decode_ms": _median_ms(lambda: decode_sdsm(frame), repeat),
            "asn1tools_encode_ms": _median_ms(lambda: spec.encode("SensorDataSharingMessage", value), repeat),
            "asn1tools_decode_ms": _median_ms(lambda: spec.decode("SensorDataSharingMessage", payload), repeat),
        })
    return {"objects": objects, "rate_hz": rate_hz, "repeat": repeat, "rows": rows,
            "paper_assumed_bytes_per_s": PAPER_ASSUMED_BPS,
            "paper_measured_json_bytes_per_s": PAPER_MEASURED_JSON_BPS,
            "not_counted": NOT_COUNTED, "python": platform.python_version(),
            "machine": platform.machine()}


def print_table(result: dict) -> None:
    print(f"SDSM with {result['objects']} vehicles at {result['rate_hz']:g} Hz, median of "
          f"{result['repeat']} calls (Python {result['python']}, {result['machine']}); {NOT_COUNTED}")
    print(f"{'content':<9}{'UPER B':>8}{'UPER B/s':>10}{'x paper':>9}{'JSON B':>8}{'JSON B/s':>10}"
          f"{'enc ms':>8}{'dec ms':>8}{'asn1 enc':>10}{'asn1 dec':>10}")
    for r in result["rows"]:
        print(f"{r['content']:<9}{r['uper_bytes']:>8}{r['uper_bytes_per_s']:>10.0f}{r['vs_paper_assumed']:>9.2f}"
              f"{r['json_bytes']:>8}{r['json_bytes_per_s']:>10.0f}{r['encode_ms']:>8.2f}{r['decode_ms']:>8.2f}"
              f"{r['asn1tools_encode_ms']:>10.2f}{r['asn1tools_decode_ms']:>10.2f}")
    print(f"{'paper':<9}{'44/obj':>8}{PAPER_ASSUMED_BPS:>10}{1.0:>9.2f}{'':>8}{PAPER_MEASURED_JSON_BPS:>10}"
          "   (OmniV2X paper: 16 x 44 B x 2 Hz; 4231 B/s = its parsed JSON)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="200 repetitions instead of 2000")
    parser.add_argument("--repeat", type=int, help="repetitions per timing (overrides --quick)")
    parser.add_argument("--objects", type=int, default=16, help="objects per SDSM (default 16)")
    parser.add_argument("--rate", type=float, default=2.0, help="SDSM rate in Hz (default 2)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object on the last line")
    args = parser.parse_args(argv)
    repeat = args.repeat or (200 if args.quick else 2000)
    if not 1 <= args.objects <= 256 or repeat < 1 or not 0 < args.rate <= 100:
        parser.error("--objects must be 1..256, --repeat >= 1, --rate in (0, 100]")
    result = run(args.objects, args.rate, repeat)
    print_table(result)
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
