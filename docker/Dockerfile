# One image for both services; the command picks which (see docker/k8s/).
# Build from the repository root:  docker build -f docker/Dockerfile -t fruitmap:0.1.0 .
FROM python:3.11-slim

# open3d needs libusb-1.0 at import time; libgomp for torch/open3d threads.
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends libusb-1.0-0 libgomp1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/fruitmap
# CPU torch first (an unpinned torch pulls a multi-GB CUDA build).
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
COPY pyproject.toml README.md ./
COPY fruitmap ./fruitmap
COPY services ./services
COPY clients ./clients
RUN pip install --no-cache-dir .

RUN useradd --create-home --uid 10001 fruitmap
USER fruitmap
ENV PYTHONUNBUFFERED=1
EXPOSE 50051 50052
# Kubernetes sends SIGTERM: the server turns NOT_SERVING, then stops within its grace period.
ENTRYPOINT ["fruitmap"]
# A container serves its network: bind all interfaces (the default is loopback only).
CMD ["serve", "completer", "--host", "0.0.0.0", "--port", "50051"]
