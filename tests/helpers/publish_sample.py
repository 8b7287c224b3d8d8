"""Publish a fully populated message until stopped: publish_sample.py TYPE TOPIC.

TYPE is a type name such as hexabio_msgs/msg/Fault. The message (see msg_samples.sample) goes
out with reliable QoS every 50 ms while a subscriber is matched; the process ends by itself
after LIFETIME seconds so that a forgotten one does not linger.
"""

import sys
import time

from msg_samples import message_class, sample
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy

LIFETIME = 60.0  # s
PERIOD = 0.05  # s


def main(argv):
    type_name, topic = argv
    cls = message_class(type_name)
    rclpy.init()
    try:
        node = rclpy.create_node('publish_sample')
        publisher = node.create_publisher(
            cls, topic, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        message = sample(cls)
        end = time.monotonic() + LIFETIME
        while rclpy.ok() and time.monotonic() < end:
            if publisher.get_subscription_count():
                publisher.publish(message)
            time.sleep(PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main(sys.argv[1:])
