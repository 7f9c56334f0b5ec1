"""Attribute bags that stand in for protobuf messages: nested messages appear on first access."""


class Message:
    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        child = Message()
        object.__setattr__(self, name, child)
        return child

    def to_dict(self):
        out = {}
        for k, v in vars(self).items():
            if isinstance(v, Message):
                out[k] = v.to_dict()
            elif isinstance(v, Repeated):
                out[k] = [x.to_dict() for x in v]
            else:
                out[k] = v
        return out


class Repeated(list):
    def add(self):
        item = Message()
        self.append(item)
        return item
