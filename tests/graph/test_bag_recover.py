"""ftc_bag_recover tells the truth: a flipped bit in a chunk is found by its checksum, the chunk is
reported and skipped, the chunks after it are kept, the counts are those of the file, and the
console script (on the venv's PATH) exits 1; a whole bag verifies and exits 0."""
import subprocess
import sys
from pathlib import Path

import pytest

from ftc_bag.recovery import recover
from ftc_ros_common.exit_codes import EXIT_OK, EXIT_RUN_FAILED
from test_recorder import DT_NS, metadata_yaml, read_mcap, read_rosbags, validate_crcs, write_bag

SCRIPT = Path(sys.executable).parent / 'ftc_bag_recover'   # make setup puts it on the venv's PATH
MESSAGES, PER_CHUNK = 450, 100


def steps_of(index):
    """The steps (message k is stamped k dt) a chunk holds, from its chunk index."""
    return range(index.message_start_time // DT_NS, index.message_end_time // DT_NS + 1)


def run_script(bag):
    result = subprocess.run([str(SCRIPT), str(bag)], capture_output=True, text=True, timeout=60)
    print(f'\nftc_bag_recover exited {result.returncode}:\n{result.stderr}{result.stdout}')
    return result


def flipped_bag(path, chunk, bit=4):
    """A finished bag of MESSAGES JointStates (a chunk per PER_CHUNK) with one bit flipped in the
    middle of chunk `chunk`'s data; returns the mcap file and the chunk indexes."""
    writer = write_bag(path, MESSAGES, chunk_every=PER_CHUNK)
    writer.flush()
    indexes = list(writer._writer._chunk_indexes)
    index = indexes[chunk]
    writer.close()
    mcap = path / f'{path.name}_0.mcap'
    data = bytearray(mcap.read_bytes())
    data[index.chunk_start_offset + index.chunk_length // 2] ^= 1 << bit
    mcap.write_bytes(bytes(data))
    return mcap, indexes


@pytest.mark.timeout(60)
def test_a_flipped_bit_is_reported_skipped_and_exits_1(tmp_path):
    bag = tmp_path / 'bag'
    _mcap, indexes = flipped_bag(bag, chunk=2)
    lost = steps_of(indexes[2])
    with pytest.raises(Exception, match='(?i)crc|checksum'):    # the damage, as readers see it
        validate_crcs(bag)
    assert metadata_yaml(bag)['message_count'] == MESSAGES          # what the recorder wrote
    result = run_script(bag)
    assert result.returncode == EXIT_RUN_FAILED
    damage = [line for line in result.stderr.splitlines() if 'chunk at byte' in line]
    assert len(damage) == 1, result.stderr
    assert f'checksum mismatch, {len(lost)} messages lost; skipped' in damage[0]
    kept = [k for k in range(MESSAGES) if k not in lost]
    assert f'{len(kept)} messages (metadata.yaml claimed {MESSAGES})' in result.stdout
    # the bag now reads with CRCs checked, holds every other chunk, and says so
    validate_crcs(bag)
    messages, _ = read_rosbags(bag)
    assert [int(m.position[0]) for _, m in messages['/joint_states']] == kept
    assert metadata_yaml(bag)['message_count'] == len(kept)
    _decoded, summary, records, _ = read_mcap(bag)
    assert summary.statistics.message_count == len(kept)
    assert records['ftc_run']['scenario'] == 'unit'
    # recovering again finds nothing more to lose
    assert run_script(bag).returncode == EXIT_OK
    assert metadata_yaml(bag)['message_count'] == len(kept)


def test_a_whole_bag_verifies_and_exits_0(tmp_path):
    bag = tmp_path / 'whole'
    write_bag(bag, MESSAGES, chunk_every=PER_CHUNK).close()
    before = (bag / 'whole_0.mcap').read_bytes()
    result = run_script(bag)
    assert result.returncode == EXIT_OK and 'complete and verified' in result.stdout
    assert (bag / 'whole_0.mcap').read_bytes() == before     # kept byte for byte
    report = recover(bag)
    assert report.complete and not report.lost and report.messages == MESSAGES


@pytest.mark.parametrize('chunk', [1, 0])
def test_a_flipped_bit_in_a_bag_of_a_killed_recorder(tmp_path, chunk):
    """A bag cut inside its last chunk (a killed recorder, no summary) with a damaged chunk: both
    losses are reported. The first chunk holds the only copy of the channel: its damage loses
    every message after it as well, and says so."""
    bag = tmp_path / 'cut'
    mcap, indexes = flipped_bag(bag, chunk=chunk)
    mcap.write_bytes(mcap.read_bytes()[:indexes[-1].chunk_start_offset + 100])
    report = recover(bag)
    damaged, last = steps_of(indexes[chunk]), steps_of(indexes[-1])
    assert report.lost and not report.complete and report.dropped_bytes == 100
    assert [d.what for d in report.damaged] == ['chunk']
    assert report.damaged[0].messages == len(damaged)
    closed = MESSAGES - len(damaged) - len(last)      # messages of the other closed chunks
    if chunk == 0:
        assert report.messages == 0 and report.orphaned == closed
    else:
        assert report.messages == closed and report.orphaned == 0
        steps = [int(m.position[0]) for _, m in read_rosbags(bag)[0]['/joint_states']]
        assert steps == [k for k in range(last[0]) if k not in damaged]
    assert metadata_yaml(bag)['message_count'] == report.messages
