/* test_boot_info.c: what the reset cause and the brown-out level mean, by bootloader and fuse;
 * and that STATUS and HELLO_REPLY carry them. */
#include <unity.h> /* first, as in every suite: PlatformIO finds the framework by it */

#include "app_harness.h"

#include "boot_info.h"

void setUp(void) { ah_setup(); }
void tearDown(void) {}

#define POWER_ON 0x01
#define EXTERNAL 0x02
#define BROWN_OUT 0x04
#define WATCHDOG 0x08

static void test_stock_uno_optiboot_gives_unknown_not_r2_garbage(void)
{
    /* optiboot 4.4 (the stock UNO) cleared MCUSR and left r2 as it was */
    TEST_ASSERT_EQUAL_INT(BOOT_RESET_UNKNOWN, boot_reset_cause(0x00, 0x5A, 0x0404));
    TEST_ASSERT_EQUAL_INT(BOOT_RESET_UNKNOWN, boot_reset_cause(0x00, 0x08, 0x0404));
    TEST_ASSERT_EQUAL_INT(BOOT_RESET_UNKNOWN, boot_reset_cause(0x00, 0x02, 0x0405));
}

static void test_optiboot_from_4_6_hands_mcusr_over_in_r2(void)
{
    TEST_ASSERT_EQUAL_INT(WATCHDOG, boot_reset_cause(0x00, 0x08, 0x0406));
    TEST_ASSERT_EQUAL_INT(BROWN_OUT | POWER_ON, boot_reset_cause(0x00, 0x05, 0x0800));
    TEST_ASSERT_EQUAL_INT(EXTERNAL, boot_reset_cause(0x00, 0xF2, 0x0802)); /* high bits are not flags */
    /* it handed over nothing: still unknown, not "no cause" */
    TEST_ASSERT_EQUAL_INT(BOOT_RESET_UNKNOWN, boot_reset_cause(0x00, 0x00, 0x0800));
}

static void test_mcusr_left_alone_is_the_truth(void)
{
    /* no bootloader (erased version word) or one that does not clear MCUSR */
    TEST_ASSERT_EQUAL_INT(POWER_ON, boot_reset_cause(0x01, 0x5A, 0xFFFF));
    TEST_ASSERT_EQUAL_INT(WATCHDOG, boot_reset_cause(0x08, 0x01, 0x0404));
    /* nothing left and no optiboot word: some bootloader cleared it */
    TEST_ASSERT_EQUAL_INT(BOOT_RESET_UNKNOWN, boot_reset_cause(0x00, 0x08, 0xFFFF));
}

static void test_bod_level_from_the_extended_fuse(void)
{
    TEST_ASSERT_EQUAL_INT(2700, boot_bod_mv(0xFD)); /* stock UNO */
    TEST_ASSERT_EQUAL_INT(4300, boot_bod_mv(0xFC)); /* the recommended setting */
    TEST_ASSERT_EQUAL_INT(1800, boot_bod_mv(0xFE));
    TEST_ASSERT_EQUAL_INT(0, boot_bod_mv(0xFF));      /* off */
    TEST_ASSERT_EQUAL_INT(0xFFFF, boot_bod_mv(0xF8)); /* reserved */
}

static void test_status_and_hello_carry_them(void)
{
    fake_bod_mv = 2700;
    cnp_status_t s = ah_status();
    TEST_ASSERT_EQUAL_INT(2700, s.brown_out_mv);
    fake_reset_cause = BOOT_RESET_UNKNOWN;
    ah_hello();
    ah_settle();
    const fw_reply_t *r = ah_find(ah_collect(), CNP_MSG_HELLO_REPLY);
    TEST_ASSERT_NOT_NULL(r);
    cnp_hello_reply_t h;
    TEST_ASSERT_TRUE(cnp_hello_reply_unpack(r->payload, r->len, &h));
    TEST_ASSERT_EQUAL_INT(CNP_RESET_CAUSE_UNKNOWN, h.reset_cause);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_stock_uno_optiboot_gives_unknown_not_r2_garbage);
    RUN_TEST(test_optiboot_from_4_6_hands_mcusr_over_in_r2);
    RUN_TEST(test_mcusr_left_alone_is_the_truth);
    RUN_TEST(test_bod_level_from_the_extended_fuse);
    RUN_TEST(test_status_and_hello_carry_them);
    return UNITY_END();
}
