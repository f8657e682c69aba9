"""ftc_ros_common.diagnostics: a status's key-value pairs read back as status() wrote them."""
from ftc_ros_common import diagnostics


def test_values_reads_back_the_pairs_status_wrote():
    st = diagnostics.status('node: part', diagnostics.WARN, 'text', count=3, rate=0.1234567,
                            law='x')
    assert diagnostics.values(st) == {'count': '3', 'rate': '0.123457', 'law': 'x'}
    assert diagnostics.values(diagnostics.status('node: part', diagnostics.OK, 'text')) == {}
