"""A domain reservation shared by two graphs (fara_bringup.domain.DomainReservation.share): the
domain stays reserved until every holder has released it."""
import pytest

from fara_bringup.domain import reserve_domain


def test_a_shared_reservation_holds_the_domain_until_both_release_it():
    first = reserve_domain()
    second = first.share()
    assert second.id == first.id
    first.release()
    with pytest.raises(RuntimeError, match=f'ROS domain {first.id} is in use'):
        reserve_domain(first.id)                  # the second holder keeps it
    second.release()
    reserve_domain(first.id).release()            # free once both have released it
    with pytest.raises(RuntimeError, match='was released; nothing to share'):
        first.share()
