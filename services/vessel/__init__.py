"""The onboard side: a MAVLink bridge that flies a wmplan plan on ArduRover / ArduSub."""
