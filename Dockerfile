# Exoskeleton controller stack on a full ROS 2 Jazzy install: the real ros2cli and rosbag2.
#   docker build -t exo-stack .
#   docker run --rm -it exo-stack ros2 run exo_controller ecn_node --ros-args -p model:=ecn_level
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3-pip ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/exo
COPY requirements-docker.txt ./
# Python deps from PyPI next to apt's ROS (PEP 668: the image's Python is system-managed).
RUN pip3 install --no-cache-dir --break-system-packages -r requirements-docker.txt

COPY docker docker
COPY config config
COPY ros_ws/src ros_ws/src
COPY models models
COPY data data
COPY bin/exo-eval bin/exo-sim bin/
COPY scripts scripts
COPY env.sh Makefile README.md ./

# Build with the image's colcon; `ros2 run` and `ros2 bag` are the real tools here.
RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths ros_ws/src --build-base ros_ws/build --install-base ros_ws/install

# Nodes stay on this machine: discovery range and a loopback/shared-memory transport profile.
ENV EXO_MODELS_DIR=/opt/exo/models \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    FASTRTPS_DEFAULT_PROFILES_FILE=/opt/exo/config/fastdds_localhost.xml \
    FASTDDS_DEFAULT_PROFILES_FILE=/opt/exo/config/fastdds_localhost.xml \
    PATH=/opt/exo/bin:$PATH
RUN printf 'source /opt/ros/jazzy/setup.bash\nsource /opt/exo/ros_ws/install/setup.bash\n' \
    >> /etc/bash.bashrc
RUN cp docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
