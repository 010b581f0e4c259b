/* Prints the V4L2 structure layouts and request numbers that hardware/src/camera/v4l2.rs
 * declares, from the kernel's own header, as reference.txt for its tests:
 *
 *   gcc hardware/tests/v4l2/probe.c -o /tmp/v4l2-probe && /tmp/v4l2-probe > hardware/tests/v4l2/reference.txt
 */
#include <stddef.h>
#include <stdio.h>
#include <linux/version.h>
#include <linux/videodev2.h>

#define SIZE(name, type) printf("sizeof_%s=%zu\n", name, sizeof(type))
#define OFFSET(name, type, member) printf("offset_%s=%zu\n", name, offsetof(type, member))
#define HEX(name, value) printf("%s=0x%lx\n", name, (unsigned long)(value))

int main(void) {
    printf("# linux/videodev2.h of kernel headers %d.%d.%d, x86-64, gcc %d.%d\n",
           LINUX_VERSION_CODE >> 16, (LINUX_VERSION_CODE >> 8) & 0xff, LINUX_VERSION_CODE & 0xff,
           __GNUC__, __GNUC_MINOR__);
    SIZE("capability", struct v4l2_capability);
    SIZE("format", struct v4l2_format);
    SIZE("buffer", struct v4l2_buffer);
    SIZE("requestbuffers", struct v4l2_requestbuffers);
    SIZE("pix_format", struct v4l2_pix_format);
    SIZE("streamparm", struct v4l2_streamparm);
    OFFSET("format.fmt", struct v4l2_format, fmt);
    OFFSET("buffer.timestamp", struct v4l2_buffer, timestamp);
    OFFSET("buffer.sequence", struct v4l2_buffer, sequence);
    OFFSET("buffer.memory", struct v4l2_buffer, memory);
    OFFSET("buffer.m", struct v4l2_buffer, m);
    OFFSET("buffer.length", struct v4l2_buffer, length);
    OFFSET("buffer.request_fd", struct v4l2_buffer, request_fd);
    OFFSET("pix.bytesperline", struct v4l2_pix_format, bytesperline);
    OFFSET("cap.device_caps", struct v4l2_capability, device_caps);
    OFFSET("captureparm.timeperframe", struct v4l2_captureparm, timeperframe);
    HEX("VIDIOC_QUERYCAP", VIDIOC_QUERYCAP);
    HEX("VIDIOC_S_FMT", VIDIOC_S_FMT);
    HEX("VIDIOC_REQBUFS", VIDIOC_REQBUFS);
    HEX("VIDIOC_QUERYBUF", VIDIOC_QUERYBUF);
    HEX("VIDIOC_QBUF", VIDIOC_QBUF);
    HEX("VIDIOC_DQBUF", VIDIOC_DQBUF);
    HEX("VIDIOC_STREAMON", VIDIOC_STREAMON);
    HEX("VIDIOC_STREAMOFF", VIDIOC_STREAMOFF);
    HEX("VIDIOC_S_PARM", VIDIOC_S_PARM);
    HEX("YUYV", V4L2_PIX_FMT_YUYV);
    HEX("UYVY", V4L2_PIX_FMT_UYVY);
    HEX("MJPG", V4L2_PIX_FMT_MJPEG);
    HEX("GREY", V4L2_PIX_FMT_GREY);
    HEX("CAP_STREAMING", V4L2_CAP_STREAMING);
    HEX("CAP_DEVICE_CAPS", V4L2_CAP_DEVICE_CAPS);
    HEX("BUF_FLAG_TIMESTAMP_MONOTONIC", V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC);
    return 0;
}
