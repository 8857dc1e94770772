"""One fixed session with five XL330s through ROBOTIS's own Python SDK (dynamixel-sdk), printed as JSON.

tests/dynamixel_sdk.rs runs the same session through our bus on the same virtual servos and compares the two
transcripts: the vendor's reference implementation and ours must see exactly the same values.
Usage: dxl_sdk_session.py PORT BAUD [bench CYCLES N_SERVOS]"""
import json
import sys
import time

import dynamixel_sdk.port_handler
from dynamixel_sdk import (COMM_SUCCESS, GroupBulkRead, GroupSyncRead, GroupSyncWrite, PacketHandler,
                           PortHandler)

IDS = [1, 2, 3, 4, 5]


def check(what, result, error=0):
    if result != COMM_SUCCESS or error != 0:
        raise SystemExit(f"{what}: result {result}, error {error}")


def le(value, size):
    return list(int(value).to_bytes(size, "little", signed=value < 0))


def session(port, ph):
    out = {}
    out["ping"] = {}
    for i in IDS:
        model, result, error = ph.ping(port, i)
        check(f"ping {i}", result, error)
        out["ping"][str(i)] = model
    # Writes of 1, 2 and 4 bytes (RAM items, torque off), then read them back one by one.
    check("write1", *ph.write1ByteTxRx(port, 1, 65, 1))             # LED
    check("write2", *ph.write2ByteTxRx(port, 2, 84, 555))           # Position P Gain
    check("write4", *ph.write4ByteTxRx(port, 3, 112, 12345))       # Profile Velocity
    value, result, error = ph.read1ByteTxRx(port, 1, 65)
    check("read1", result, error)
    out["read1"] = value
    value, result, error = ph.read2ByteTxRx(port, 2, 84)
    check("read2", result, error)
    out["read2"] = value
    value, result, error = ph.read4ByteTxRx(port, 3, 112)
    check("read4", result, error)
    out["read4"] = value
    value, result, error = ph.read1ByteTxRx(port, 4, 6)
    check("firmware", result, error)
    out["firmware"] = value
    # Sync Write of Goal Current to all five, Sync Read it back.
    sw = GroupSyncWrite(port, ph, 102, 2)
    for i in IDS:
        sw.addParam(i, le(10 * i, 2))
    check("sync write", sw.txPacket())
    sr = GroupSyncRead(port, ph, 102, 2)
    for i in IDS:
        sr.addParam(i)
    check("sync read", sr.txRxPacket())
    out["sync_read"] = {str(i): sr.getData(i, 102, 2) for i in IDS}
    # Fast Sync Read of the 10-byte block at 126 (current, velocity, position).
    fr = GroupSyncRead(port, ph, 126, 10)
    for i in IDS:
        fr.addParam(i)
    check("fast sync read", fr.fastSyncRead())
    out["fast_sync_read"] = {
        str(i): [fr.getData(i, 126, 2), fr.getData(i, 128, 4), fr.getData(i, 132, 4)] for i in IDS
    }
    # Bulk Read of different items from each servo.
    items = [(1, 65, 1), (2, 84, 2), (3, 112, 4), (4, 0, 2), (5, 132, 4)]
    br = GroupBulkRead(port, ph)
    for i, addr, n in items:
        br.addParam(i, addr, n)
    check("bulk read", br.txRxPacket())
    out["bulk_read"] = {str(i): br.getData(i, addr, n) for i, addr, n in items}
    return out


def bench(port, ph, cycles, ids):
    """One Fast Sync Read of the 10-byte block and one Sync Write of Goal Position per cycle."""
    fr = GroupSyncRead(port, ph, 126, 10)
    for i in ids:
        fr.addParam(i)
    sw = GroupSyncWrite(port, ph, 116, 4)
    for i in ids:
        sw.addParam(i, le(2048, 4))
    start = time.perf_counter()
    for _ in range(cycles):
        check("fast sync read", fr.fastSyncRead())
        check("sync write", sw.txPacket())
    return (time.perf_counter() - start) / cycles * 1e6


def main():
    port = PortHandler(sys.argv[1])
    if not port.openPort():
        raise SystemExit(f"cannot open {sys.argv[1]}")
    port.setBaudRate(int(sys.argv[2]))
    ph = PacketHandler(2.0)
    if len(sys.argv) > 3 and sys.argv[3] == "bench":
        cycles, n = int(sys.argv[4]), int(sys.argv[5])
        first = int(sys.argv[6]) if len(sys.argv) > 6 else 1
        print(json.dumps({"us_per_cycle": bench(port, ph, cycles, list(range(first, first + n)))}))
    else:
        # The SDK waits for a reply for twice an FTDI adapter's 16 ms latency timer plus 2 ms. The session compares
        # values, not timing, and on a loaded machine this process or the simulator can be held off a CPU for
        # ~100 ms (a stress run's ping timed out, 2026-12-24): a reply may take up to half a second here.
        dynamixel_sdk.port_handler.LATENCY_TIMER = 250
        print(json.dumps(session(port, ph), sort_keys=True))
    port.closePort()


if __name__ == "__main__":
    main()
