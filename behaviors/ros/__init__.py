"""ROS 2 adapters of the mission (optional, the ``[ros]`` extra): the simulated robot as a node around the same
:class:`behaviors.session.MissionSession` as ``eventbot-mission``, and the ``eventbot-ros`` command."""
