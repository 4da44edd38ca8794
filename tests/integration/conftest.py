from mqtt.fixtures import broker, link, own_broker, vehicle_id

__all__ = ["broker", "link", "own_broker", "vehicle_id"]
